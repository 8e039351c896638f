"""The operator outranks the companion: a real ground station (pymavlink, ardupilotmega dialect, on the
SITL's GCS port over UDP) drives the vehicle beside a real companion process.

- command (the default on the project's SITL): an operator HOLD mid-run makes the companion stand
  down within one step (STATUSTEXT and a `stand_down` event), after which it uploads nothing and
  sets no mode; AUTO from the operator resumes it.
- advise and propose change nothing on the vehicle (mission, mode, arming) until told; the
  operator's MAV_CMD_USER_1 accepts a proposal (a wrong goal is DENIED), and then it drives.
- a mission the operator uploads is found by the companion's periodic read-back: it stands down.
- a vehicle that is not the project's SITL gets `advise` by default: no mission upload.
"""
from __future__ import annotations

import time

import pytest

from etgoa_msgs.mavlink import etgoa as mav
from tests.support.e2e import (
    AUTO,
    COMPANION_COMPID,
    DEMO,
    SilentOnUpload,
    free_port,
    free_tcp_endpoint,
    peer_connect,
    wait_for,
    watch_listening,
)

pytestmark = pytest.mark.integration
HOLD = 4
SEED = 0


def _texts(gcs, since: float = 0.0) -> list[str]:
    return [t for _, t in gcs.texts(COMPANION_COMPID, since=since)]


def _vehicle_beats(gcs, since: float) -> list:
    return gcs.of("HEARTBEAT", since, compid=1)


def _command(gcs, cmd: int, *params: float, target=(1, 1), timeout: float = 5.0):
    """COMMAND_LONG from the GCS; its COMMAND_ACK from the target component."""
    t = time.monotonic()
    p = list(params) + [0.0] * (7 - len(params))
    gcs.conn.mav.command_long_send(target[0], target[1], cmd, 0, *p)
    return wait_for(lambda: next((m for m in gcs.of("COMMAND_ACK", t, compid=target[1]) if m.command == cmd), None),
                    timeout, f"COMMAND_ACK of {cmd} from {target}")


def _mission_count(gcs) -> int:
    """The vehicle's mission item count, downloaded by the GCS (home counts: 1 = no mission)."""
    t = time.monotonic()
    gcs.conn.mav.mission_request_list_send(1, 1, 0)
    m = wait_for(lambda: next(iter(gcs.of("MISSION_COUNT", t, compid=1)), None), 5, "MISSION_COUNT")
    gcs.conn.mav.mission_ack_send(1, 1, 0, 0)
    return m.count


def _unchanged_for(gcs, seconds: float) -> None:
    """The vehicle stays as the SITL starts: disarmed, HOLD, no mission."""
    t = time.monotonic()
    time.sleep(seconds)
    # up to the first heartbeat after the window: at 1 Hz, a window of a second or so can hold
    # none (a beat late by a few ms on a loaded machine), and the state at its end is the point
    wait_for(lambda: _vehicle_beats(gcs, t + seconds), 5, "a vehicle heartbeat after the window")
    beats = _vehicle_beats(gcs, t)
    assert beats and all(b.custom_mode == HOLD and not b.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED for b in beats)
    assert _mission_count(gcs) == 1


def _driving_at_step_4(procs, onboard: int, gcs_port: int, ep: str, watch) -> None:
    """The demo's companion (its feed on `ep`) and a lockstep SITL at 4x, once the companion drives it."""
    procs.companion(DEMO, onboard, "rover1", seed=SEED, zenoh=peer_connect(ep))
    procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 4, seed=SEED)
    wait_for(lambda: any(t["step"] >= 4 and t["mode"] == "AUTO" for t in watch.of("rover1", "telemetry")),
             60, "the companion driving, step 4")


def test_an_operator_hold_mid_run_stands_the_companion_down_until_auto_is_restored(procs, mavgcs):
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    gcs = mavgcs(gcs_port)
    try:
        _driving_at_step_4(procs, onboard, gcs_port, ep, watch)
        assert _command(gcs, mav.MAV_CMD_DO_SET_MODE, 1, HOLD).result == mav.MAV_RESULT_ACCEPTED
        t_hold = time.monotonic()
        down = wait_for(lambda: watch.events("rover1", "stand_down"), 10, "stand_down")[0]
        # the event and the telemetry are separate zenoh samples: the event may arrive first
        held = wait_for(lambda: [t for t in watch.of("rover1", "telemetry") if t["mode"] == "HOLD"], 10,
                        "telemetry in HOLD")
        assert down["step"] <= held[0]["step"] + 1, (down, held[0])  # within one step of seeing HOLD
        assert down["detail"]["reason"] == "mode HOLD set by the operator"
        wait_for(lambda: "ETGOA standing down: mode HOLD set by the operator" in _texts(gcs, t_hold), 5,
                 "the stand-down text")
        count = _mission_count(gcs)
        # it keeps assessing and reporting, but the vehicle stays held and its mission is not touched
        wait_for(lambda: any(t["step"] >= down["step"] + 8 for t in watch.of("rover1", "telemetry")), 30,
                 "eight more steps")
        beats = _vehicle_beats(gcs, t_hold + 0.5)
        assert beats and all(b.custom_mode == HOLD for b in beats)
        assert _mission_count(gcs) == count
        assert not [e for t, e in watch.arrivals("rover1", "event") if t >= t_hold and e["kind"] == "goal_changed"]

        assert _command(gcs, mav.MAV_CMD_DO_SET_MODE, 1, AUTO).result == mav.MAV_RESULT_ACCEPTED
        resumed = wait_for(lambda: watch.events("rover1", "resumed"), 10, "resumed")[0]
        assert resumed["detail"]["by"] == "mode"
        # the text goes out first, but over UDP and through the SITL's relay: the zenoh event can beat it
        wait_for(lambda: "ETGOA resumed: operator set AUTO" in _texts(gcs, t_hold), 5, "the resumed text")
        wait_for(lambda: any(t["step"] > resumed["step"] + 2 and t["mode"] == "AUTO"
                             for t in watch.of("rover1", "telemetry")), 20, "driving again")
    finally:
        watch.close()


def _mission(gcs) -> list:
    """The vehicle's mission items, downloaded by the GCS."""
    n = _mission_count(gcs)
    items = []
    for seq in range(n):
        t = time.monotonic()
        gcs.conn.mav.mission_request_int_send(1, 1, seq, 0)
        items.append(wait_for(lambda: next((m for m in gcs.of("MISSION_ITEM_INT", t, compid=1) if m.seq == seq), None),
                              5, f"MISSION_ITEM_INT {seq}"))
    gcs.conn.mav.mission_ack_send(1, 1, 0, 0)
    return items


def _upload(gcs, items) -> None:
    """The operator's own mission, uploaded as any GCS does (MISSION_COUNT, the items asked for, MISSION_ACK)."""
    t = time.monotonic()
    gcs.conn.mav.mission_count_send(1, 1, len(items), 0)
    sent = set()
    while len(sent) < len(items):
        req = wait_for(lambda: next((m for m in gcs.of("MISSION_REQUEST_INT", t, compid=1) if m.seq not in sent), None),
                       5, "MISSION_REQUEST_INT")
        it = items[req.seq]
        gcs.conn.mav.mission_item_int_send(1, 1, req.seq, it.frame, it.command, int(req.seq == 1), 1, 0, 0, 0, 0,
                                           it.x, it.y, it.z, 0)
        sent.add(req.seq)
    ack = wait_for(lambda: next(iter(gcs.of("MISSION_ACK", t, compid=1)), None), 5, "MISSION_ACK")
    assert ack.type == mav.MAV_MISSION_ACCEPTED


def test_a_mission_the_operator_uploads_makes_the_companion_stand_down(procs, mavgcs):
    """The companion reads its mission back every 5 s (answered between frames, no step waits for
    it) and once more right before it re-targets; one that drives elsewhere is the operator's: it
    stands down and leaves it. (On this seed the companion re-targets at step 11, before the first
    periodic read: without the read before re-targeting it overwrote the operator's mission.)"""
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    gcs = mavgcs(gcs_port)
    try:
        _driving_at_step_4(procs, onboard, gcs_port, ep, watch)
        ours = _mission(gcs)
        assert len(ours) == 2
        theirs = list(ours)
        theirs[1] = type("Item", (), {"frame": ours[1].frame, "command": ours[1].command, "x": ours[1].x + 3000,
                                      "y": ours[1].y, "z": ours[1].z})()  # ~33 m north: no goal of the spec
        t_up = time.monotonic()
        _upload(gcs, theirs)
        down = wait_for(lambda: watch.events("rover1", "stand_down"), 15, "stand_down")[0]
        assert down["detail"]["reason"] == "mission replaced by the operator"
        wait_for(lambda: "ETGOA standing down: mission replaced by the operator" in _texts(gcs, t_up), 5,
                 "the stand-down text")
        wait_for(lambda: any(t["step"] >= down["step"] + 4 for t in watch.of("rover1", "telemetry")), 30,
                 "four more steps")
        assert _mission(gcs)[1].x == ours[1].x + 3000  # the operator's mission stays
    finally:
        watch.close()


def test_advise_changes_nothing_on_the_vehicle(procs, mavgcs):
    onboard, gcs_port = free_port(), free_port()
    gcs = mavgcs(gcs_port)
    comp = procs.companion(DEMO, onboard, "rover1", "--no-feed", "--authority", "advise", seed=SEED)
    procs.sitl(DEMO, onboard, gcs_port, "--lockstep", seed=SEED)
    wait_for(lambda: [t for t in _texts(gcs) if t.startswith("ETGOA advises A")], 60, "the advice")
    # the assessment is reported as ever (its text may follow the advice's NOTICE by a moment)
    wait_for(lambda: [t for t in _texts(gcs) if t.startswith("ETGOA A")], 10, "the confidence report")
    _unchanged_for(gcs, 3.0)
    assert "authority advise (given)" in comp.output()
    # an acknowledgement cannot give an advisor the vehicle
    assert _command(gcs, mav.MAV_CMD_USER_1, 0, target=(1, COMPANION_COMPID)).result == mav.MAV_RESULT_DENIED
    _unchanged_for(gcs, 1.5)


def test_propose_waits_for_the_operators_acknowledgement_then_drives(procs, mavgcs):
    onboard, gcs_port = free_port(), free_port()
    gcs = mavgcs(gcs_port)
    procs.companion(DEMO, onboard, "rover1", "--no-feed", "--authority", "propose", "--arm", seed=SEED)
    procs.sitl(DEMO, onboard, gcs_port, "--lockstep", seed=SEED)
    text = wait_for(lambda: next((t for t in _texts(gcs) if t.startswith("ETGOA proposes A")), None), 60,
                    "the proposal")
    number = int(text.rsplit("p1=", 1)[1])
    goal = text.split()[2]
    assert goal == f"A{number}"  # demo.toml's goals are A1, A2, A3 in order
    _unchanged_for(gcs, 3.0)
    wrong = number % 3 + 1
    assert _command(gcs, mav.MAV_CMD_USER_1, wrong, target=(1, COMPANION_COMPID)).result == mav.MAV_RESULT_DENIED
    _unchanged_for(gcs, 1.0)
    t_yes = time.monotonic()
    assert _command(gcs, mav.MAV_CMD_USER_1, number, target=(1, COMPANION_COMPID)).result == mav.MAV_RESULT_ACCEPTED
    wait_for(lambda: any(b.custom_mode == AUTO and b.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
                         for b in _vehicle_beats(gcs, t_yes)), 10, "AUTO, armed")
    assert _mission_count(gcs) == 2
    # the vehicle's heartbeat shows AUTO, armed as soon as it arms, before the companion has its
    # ack and says where it drives: the text can come after the heartbeat and the mission download
    wait_for(lambda: f"ETGOA driving to {goal}" in _texts(gcs, t_yes), 5, "the driving text")


def test_a_vehicle_that_is_not_the_projects_sitl_is_only_advised(procs):
    port = free_port()
    comp = procs.companion(DEMO, port, "rover1", "--no-feed", seed=SEED)
    vehicle = SilentOnUpload(port)  # no ETGOA_* parameters: not the project's SITL
    try:
        wait_for(lambda: "event advice" in comp.output(), 60, "an assessment reported as advice")
        time.sleep(1.0)
        assert vehicle.silent_at is None  # it never began a mission upload
        assert "authority advise (a vehicle that is not the project's SITL)" in comp.output()
    finally:
        vehicle.close()
