"""Link health with real processes: the vehicle dies, freezes or restarts; the companion dies and restarts.

A restarted SITL is a new vehicle boot, and a new boot is a new episode from step 0 (the SITL
keeps nothing across processes: world, mission and clock start afresh). In lockstep that new
episode must equal the in-process run of the same seed. A frozen SITL (SIGSTOP, then SIGCONT)
is the same boot coming back after a link outage: the companion resyncs and the episode goes
on to the in-process outcome. The companion's own death is tested in real time (in lockstep the
vehicle would just wait for it): the vehicle keeps driving its mission in AUTO, and a new
companion resumes from the vehicle's state.
"""
import json
import time

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from tests.support.e2e import (
    AUTO,
    COMPANION_COMPID,
    SilentOnUpload,
    free_port,
    free_tcp_endpoint,
    paper_demo,
    peer_connect,
    wait_for,
    watch_listening,
)

pytestmark = pytest.mark.integration
DEMO = paper_demo()  # the scenario below is the paper's belief and SI (tests/support/e2e.py)
SPEC = load_spec(DEMO)
SEED = 8  # demo.toml: A3, then A1 from step 36 on, delivered at step 75 (22 assessments)
LOST_WITHIN_S = 3.0


@pytest.fixture(scope="module")
def reference():
    r = run_episode(SPEC, spec_policies(SPEC), "etgoa", SEED)
    return [(a.step, a.trigger, SPEC.goals[a.chosen].name) for a in r.assessments]


def _triples(assessments):
    return [(a["step"], a["trigger"], a["chosen"]) for a in assessments]


def _arrival(watch, vehicle, kind, since=0.0):
    return next((t for t, e in watch.arrivals(vehicle, "event") if e.get("kind") == kind and t >= since), None)


def test_sitl_killed_and_restarted_gives_link_lost_then_a_new_episode(procs, mavgcs, tmp_path, reference):
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    gcs = mavgcs(gcs_port)
    try:
        companion = procs.companion(DEMO, onboard, "rover1", seed=SEED, zenoh=peer_connect(ep))
        sitl = procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 5, seed=SEED)
        # kill early (step 5): a restarted vehicle's step 0 lies within the late-duplicate window
        wait_for(lambda: any(t["step"] >= 5 for t in watch.of("rover1", "telemetry")), 40, "step 5")
        t_kill = time.monotonic()
        sitl.kill()
        wait_for(lambda: _arrival(watch, "rover1", "link_lost"), 10, "link_lost")
        # the event follows the last telemetry: one thread publishes both, at one zenoh priority, and
        # zenoh keeps a priority's messages in order on a link (docs/feed.md, QoS)
        killed_at = watch.of("rover1", "telemetry")[-1]["step"]
        assert _arrival(watch, "rover1", "link_lost") - t_kill <= LOST_WITHIN_S
        lost = watch.events("rover1", "link_lost")[0]
        assert lost["step"] is None and lost["detail"]["last_step"] == killed_at
        assert lost["detail"]["since_s"] <= LOST_WITHIN_S
        assert companion.alive()

        t_restart = time.monotonic()
        procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 0, seed=SEED)  # same port, same seed
        assert companion.wait(60) == 0, companion.output()
        assert "outcome: delivered at A1 after step 75" in companion.output()
        watch.ended("rover1")  # (the exit does not wait for the last feed messages to arrive)

        kinds = [e["kind"] for e in watch.of("rover1", "event")]
        assert kinds[:3] == ["started", "link_lost", "link_restored"] and kinds[-1] == "delivered"
        restarted = [e for e in watch.events("rover1", "started") if e["detail"]["vehicle_restarts"] == 1]
        assert len(restarted) == 1 and restarted[0]["step"] == 0 and restarted[0]["detail"]["resumed"] is False
        # the new episode, from step 0, is exactly the in-process episode of this seed
        t_new = _arrival(watch, "rover1", "link_restored")
        new = [a for t, a in watch.arrivals("rover1", "assessment") if t >= t_new]
        assert _triples(new) == reference
        first = [a for t, a in watch.arrivals("rover1", "assessment") if t < t_kill]
        assert _triples(first) == reference[:len(first)]
        # the restarted vehicle got our mission again (one item after home) and drove it in AUTO
        wait_for(lambda: gcs.texts(COMPANION_COMPID, since=t_restart), 10, "texts from the restarted vehicle")
        texts = [t for _, t in gcs.texts(COMPANION_COMPID, since=t_restart)]
        assert "ETGOA link restored" in texts and "ETGOA vehicle restarted: new episode" in texts
        assert any(m.seq == 1 and m.total == 1 for m in gcs.of("MISSION_CURRENT", t_restart))
        assert any(m.custom_mode == AUTO for m in gcs.of("HEARTBEAT", t_restart, compid=1))
    finally:
        watch.close()


def test_sitl_frozen_then_resumed_is_the_same_episode_after_a_resync(procs, tmp_path, reference):
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    try:
        companion = procs.companion(DEMO, onboard, "rover1", seed=SEED, zenoh=peer_connect(ep))
        sitl = procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 20, seed=SEED)
        wait_for(lambda: any(t["step"] >= 12 for t in watch.of("rover1", "telemetry")), 40, "step 12")
        t_stop = time.monotonic()
        sitl.proc.send_signal(19)  # SIGSTOP: the vehicle (or the radio) goes silent, mid-episode
        try:
            wait_for(lambda: _arrival(watch, "rover1", "link_lost"), 10, "link_lost")
            assert _arrival(watch, "rover1", "link_lost") - t_stop <= LOST_WITHIN_S
        finally:
            sitl.proc.send_signal(18)  # SIGCONT: the same boot is back
        wait_for(lambda: watch.events("rover1", "link_restored"), 10, "link_restored")
        assert companion.wait(60) == 0, companion.output()
        watch.ended("rover1")  # (the exit does not wait for the last feed messages to arrive)
        # not a new episode: one `started`, and the whole run equals the in-process episode
        assert [e["kind"] for e in watch.of("rover1", "event")] == [
            "started", "link_lost", "link_restored", "goal_changed", "delivered"]
        assert _triples(watch.of("rover1", "assessment")) == reference
        steps = [t["step"] for t in watch.of("rover1", "telemetry")]
        assert steps == list(range(76))  # no step lost or handled twice across the outage
    finally:
        watch.close()


def test_companion_killed_vehicle_keeps_its_mission_and_a_new_companion_resumes(procs, mavgcs, tmp_path):
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    log = tmp_path / "assessments.jsonl"
    watch = watch_listening(ep)
    gcs = mavgcs(gcs_port)
    try:
        first = procs.companion(DEMO, onboard, "rover1", seed=SEED, log=log, zenoh=peer_connect(ep))
        procs.sitl(DEMO, onboard, gcs_port, "--speedup", 4, seed=SEED)  # real time: it does not wait for us
        wait_for(lambda: watch.alive("rover1") == ["PUT"], 30, "the first companion's token")
        wait_for(lambda: any(t["step"] >= 4 for t in watch.of("rover1", "telemetry")), 30, "step 4")
        published = watch.of("rover1", "assessment")
        # telemetry of a step goes out after that step's assessment was logged
        wait_for(lambda: watch.of("rover1", "telemetry")[-1]["step"] >= published[-1]["step"], 5, "telemetry")
        goal = watch.of("rover1", "telemetry")[-1]["goal"]
        t_kill = time.monotonic()
        first.kill()  # SIGKILL: no goodbye, no flush at exit
        step_at_kill = watch.of("rover1", "telemetry")[-1]["step"]

        # the log holds every record published before the kill, each one complete (flushed per record)
        records = [json.loads(line) for line in log.read_text().splitlines()]
        assert _triples(records)[:len(published)] == _triples(published) and len(records) >= len(published)
        # zenoh withdraws the dead companion's liveliness token
        wait_for(lambda: watch.alive("rover1") == ["PUT", "DELETE"], 10, "the token of the killed companion gone")
        # the vehicle drives on: AUTO, armed, its mission item 1, and moving (seen on the GCS link)
        moved = wait_for(lambda: {(m.lat, m.lon) for m in gcs.of("GLOBAL_POSITION_INT", t_kill + 0.3)}
                         if len({(m.lat, m.lon) for m in gcs.of("GLOBAL_POSITION_INT", t_kill + 0.3)}) >= 3 else None,
                         15, "the vehicle moving without its companion")
        assert len(moved) >= 3
        # the positions take ~0.7 s, less than the 1 Hz heartbeat's period: wait for one in the window
        beats = wait_for(lambda: gcs.of("HEARTBEAT", t_kill + 0.3, compid=1), 5, "a vehicle heartbeat after the kill")
        assert beats and all(b.custom_mode == AUTO and b.base_mode & 128 for b in beats)  # 128: SAFETY_ARMED
        assert all(m.seq == 1 for m in gcs.of("MISSION_CURRENT", t_kill + 0.3))

        t_second = time.monotonic()
        second = procs.companion(DEMO, onboard, "rover1", seed=SEED, log=log, zenoh=peer_connect(ep))
        wait_for(lambda: watch.alive("rover1") == ["PUT", "DELETE", "PUT"], 30, "the new companion's token")
        resumed = wait_for(lambda: [a for t, a in watch.arrivals("rover1", "assessment") if t > t_second],
                           30, "the new companion's first assessment")[0]
        assert resumed["trigger"] == "resume" and resumed["step"] > step_at_kill
        # "started" follows the first assessment once the vehicle is driving again (a mission round trip)
        started = wait_for(lambda: [e for t, e in watch.arrivals("rover1", "event")
                                    if t > t_second and e["kind"] == "started"], 10, "the started event")
        assert started[0]["detail"]["resumed"] is True
        assert started[0]["detail"]["mission_goal"] == goal  # read back from the vehicle's mission
        wait_for(lambda: [t for t in watch.of("rover1", "telemetry") if t["step"] > resumed["step"] + 2], 20,
                 "the new companion following the vehicle")
        assert any(t.startswith("ETGOA ") for _, t in gcs.texts(COMPANION_COMPID, since=t_second))
        assert second.stop() == 0  # SIGTERM: a clean exit
        records = [json.loads(line) for line in log.read_text().splitlines()]
        assert "resume" in [r["trigger"] for r in records]
    finally:
        watch.close()


def test_vehicle_dying_mid_upload_is_a_lost_link_within_3s(procs, tmp_path):
    onboard, ep = free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    companion = procs.companion(DEMO, onboard, "rover1", "--authority", "command", "--arm", zenoh=peer_connect(ep))
    vehicle = SilentOnUpload(onboard)
    try:
        wait_for(lambda: vehicle.silent_at, 30, "the companion's mission upload")
        wait_for(lambda: _arrival(watch, "rover1", "link_lost"), 15, "link_lost")
        # before: the upload's retries (6 x 1.5 s) held the companion for 9 s before it noticed
        assert _arrival(watch, "rover1", "link_lost") - vehicle.last_heartbeat <= LOST_WITHIN_S
        assert companion.alive()
    finally:
        vehicle.close()
        watch.close()
