"""The outcome from the vehicle's own mission state, when the companion missed the reaching frame.

Real time (not lockstep): the vehicle does not wait for the companion, so the one ETGOA_SENSOR
frame with REACHED can be missed: a link outage over that step, or a companion (re)started after
the delivery. The vehicle knows better: its mission is complete (MISSION_CURRENT.mission_state
COMPLETE, after MISSION_ITEM_REACHED of the goal item), and it holds there. The companion must
report `delivered` (event, STATUSTEXT, exit code 0, summary line) once, and never re-arm or
re-task the finished vehicle.

demo.toml seed 5: the companion chooses A2 at step 0 and never changes (one assessment); the rover
reaches A2 at step 34 with no crater hit (in-process and so in real time: one mission, one path).
"""
from __future__ import annotations

import math
import select
import socket
import threading
import time

import pytest
from pymavlink import mavutil

from etgoa_msgs.mavlink import etgoa as mav
from mission_specs import load_spec
from tests.support.e2e import (
    AUTO,
    COMPANION_COMPID,
    DEMO,
    free_port,
    free_tcp_endpoint,
    peer_connect,
    wait_for,
    watch_listening,
)

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)
SEED = 5
GOAL = "A2"
SPEEDUP = 4  # real time, 4 steps/s: the approach takes ~9 s
HOLD = 4
NEAR = 7.0  # cells from the goal (reach radius 2): at least 5 steps before the rover arrives


def _distance(x: float, y: float, goal: str) -> float:
    g = next(g for g in SPEC.goals if g.name == goal)
    return math.hypot(g.x - x, g.y - y)


def _companion_texts(gcs, since: float) -> list[str]:
    return [t for _, t in gcs.texts(COMPANION_COMPID, since=since)]


def _assert_finished_vehicle_left_alone(gcs, since: float) -> None:
    """Since `since` and until two heartbeats after now (the companion has exited), the vehicle held:
    no AUTO, no new MISSION_ITEM_REACHED, no (re)arming text."""
    now = time.monotonic()
    wait_for(lambda: len(gcs.of("HEARTBEAT", now, compid=1)) >= 2, 10, "two heartbeats from the vehicle")
    beats = gcs.of("HEARTBEAT", since, compid=1)
    assert all(b.custom_mode == HOLD for b in beats), [b.custom_mode for b in beats]
    assert not any(b.custom_mode == AUTO for b in beats)
    assert gcs.of("MISSION_ITEM_REACHED", since) == []
    vehicle_texts = [t for _, t in gcs.texts(1, since=since)]
    assert not any(t.startswith(("Armed", "Arm:", "Reached")) for t in vehicle_texts), vehicle_texts


def _delivered_once(watch, gcs, since: float) -> dict:
    """The one `delivered` event (recovered, at A2, no hit) and its one STATUSTEXT, since `since`."""
    # read once both are in: the companion's exit does not wait for its feed message or its text
    # (relayed by the SITL) to arrive, and the two take separate ways
    watch.ended("rover1", since)
    wait_for(lambda: any(t.startswith("ETGOA delivered") for t in _companion_texts(gcs, since)), 5,
             "the delivered text")
    events = [e for t, e in watch.arrivals("rover1", "event") if t >= since]
    assert [e["kind"] for e in events].count("delivered") == 1, events
    assert not [e for e in events if e["kind"] in ("stopped", "broken")], events
    delivered = next(e for e in events if e["kind"] == "delivered")
    assert delivered["detail"] == {"goal": GOAL, "hits": 0, "recovered": True}, delivered
    texts = [t for t in _companion_texts(gcs, since) if t.startswith("ETGOA delivered")]
    assert texts == [f"ETGOA delivered at {GOAL} by t={delivered['step']}"], _companion_texts(gcs, since)
    return delivered


# ---------------------------------------------------------------------------- a (re)started companion

def test_companion_restarted_after_the_delivery_reports_it_delivered(procs, mavgcs):
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    gcs = mavgcs(gcs_port)
    try:
        first = procs.companion(DEMO, onboard, "rover1", seed=SEED, zenoh=peer_connect(ep))
        procs.sitl(DEMO, onboard, gcs_port, "--speedup", SPEEDUP, seed=SEED)
        near = wait_for(lambda: next((t for t in watch.of("rover1", "telemetry")
                                      if t["goal"] == GOAL and _distance(t["x"], t["y"], GOAL) <= NEAR), None),
                        60, f"the rover within {NEAR} cells of {GOAL}")
        t_kill = time.monotonic()
        first.kill()  # just before the rover arrives: nobody sees the reaching frame
        assert not watch.events("rover1", "delivered"), "the rover arrived before the companion was killed"
        # the vehicle drives on alone, reaches the goal and completes its mission (seen by the GCS)
        wait_for(lambda: [m for m in gcs.of("MISSION_CURRENT", t_kill) if m.mission_state == mav.MISSION_STATE_COMPLETE],
                 30, "the vehicle's mission complete")
        assert [m.seq for m in gcs.of("MISSION_ITEM_REACHED", t_kill)] == [1]
        assert any(t == f"Reached goal {GOAL} (waypoint 1)" for _, t in gcs.texts(1, since=t_kill))
        last_seen = watch.of("rover1", "telemetry")[-1]["step"]
        assert last_seen >= near["step"]

        t_second = time.monotonic()
        second = procs.companion(DEMO, onboard, "rover1", seed=SEED, zenoh=peer_connect(ep))
        assert second.wait(40) == 0, second.output()
        out = second.output()
        assert "outcome: delivered at A2 after step" in out, out

        delivered = _delivered_once(watch, gcs, t_second)
        assert delivered["step"] > last_seen
        # a finished vehicle is not re-tasked: no new episode, no assessment, no mission, no AUTO
        assert [e["kind"] for t, e in watch.arrivals("rover1", "event") if t >= t_second] == ["delivered"]
        assert not [a for t, a in watch.arrivals("rover1", "assessment") if t >= t_second]
        _assert_finished_vehicle_left_alone(gcs, t_second)
    finally:
        watch.close()


def _second_companion_after_the_end(procs, gcs, gcs_port: int, ep: str, seed: int, first_outcome: str,
                                    settle) -> tuple[str, float]:
    """A companion runs the episode to `first_outcome`; after `settle(gcs)` a second one joins the
    finished vehicle. Returns the second's output and when it started."""
    onboard = free_port()
    first = procs.companion(DEMO, onboard, "rover1", seed=seed, zenoh=peer_connect(ep))
    procs.sitl(DEMO, onboard, gcs_port, "--speedup", 10, seed=seed)
    assert first.wait(60) == 0, first.output()
    assert first_outcome in first.output()
    settle(gcs)
    t_second = time.monotonic()
    second = procs.companion(DEMO, onboard, "rover1", seed=seed, zenoh=peer_connect(ep))
    assert second.wait(40) == 0, second.output()
    return second.output(), t_second


def test_companion_started_after_the_episode_ended_reports_it_delivered(procs, mavgcs):
    def end_the_episode(gcs):
        # the vehicle holds at the goal; a GCS ends its episode (SIM_EP_STEPS below the step)
        gcs.conn.mav.param_set_send(1, 1, b"SIM_EP_STEPS", 1, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        wait_for(lambda: [t for _, t in gcs.texts(1) if t.startswith("Episode over at step")], 20, "episode over")

    gcs_port, ep = free_port(), free_tcp_endpoint()
    gcs, watch = mavgcs(gcs_port), watch_listening(ep)
    try:
        out, t_second = _second_companion_after_the_end(procs, gcs, gcs_port, ep, SEED,
                                                        "outcome: delivered at A2 after step 34", end_the_episode)
        assert "outcome: delivered at A2 after step" in out, out
        delivered = _delivered_once(watch, gcs, t_second)
        assert delivered["step"] > 34
        assert [e["kind"] for t, e in watch.arrivals("rover1", "event") if t >= t_second] == ["delivered"]
        _assert_finished_vehicle_left_alone(gcs, t_second)
    finally:
        watch.close()


@pytest.fixture(scope="module")
def broken_seed() -> int:
    """The first demo seed on which the default agent breaks the rover in-process: found, not pinned,
    so that a change to the agent's priors or draws keeps the test about what it tests."""
    from etgoa.experiments.inprocess_episode import run_episode
    from mission_specs.model.policies import spec_policies

    policies = spec_policies(SPEC)
    for seed in range(100):
        if run_episode(SPEC, policies, "etgoa", seed).broken:
            return seed
    pytest.fail("no demo seed of 100 breaks the rover")


def test_companion_started_after_the_rover_broke_believes_it_from_the_heartbeat(procs, mavgcs, broken_seed):
    # a BROKEN frame pair at an episode's start could be forged (test_e2e_hostile_link): the first
    # frames are believed only because the vehicle's heartbeat says CRITICAL as well

    def critical(gcs):
        wait_for(lambda: any(b.system_status == mav.MAV_STATE_CRITICAL for b in gcs.of("HEARTBEAT", 0, compid=1)),
                 10, "a CRITICAL heartbeat")

    gcs_port, ep = free_port(), free_tcp_endpoint()
    gcs, watch = mavgcs(gcs_port), watch_listening(ep)
    try:
        out, t_second = _second_companion_after_the_end(procs, gcs, gcs_port, ep, broken_seed,
                                                        "outcome: broken at A", critical)
        assert "outcome: broken" in out, out
        watch.ended("rover1", t_second)  # (its exit does not wait for the feed messages to arrive)
        assert [e["kind"] for t, e in watch.arrivals("rover1", "event") if t >= t_second][-1] == "broken"
    finally:
        watch.close()


# ---------------------------------------------------------------------------- a link outage over the reach

class OutageRelay:
    """A UDP relay on the companion's link that loses datagrams over the rover's arrival.

    The SITL sends to the relay (`--companion udpout:127.0.0.1:<port>`), the relay forwards to the
    companion (`udpin`) and the companion's answers back. It reads the SITL's ETGOA_SENSOR frames:
    from the first one within `near` cells of the goal the rover drives to, it drops datagrams in
    both directions (`mode` "link": all of them, a radio outage; "frames": all but heartbeats, a
    lossy link whose health stays up) until it has dropped the frame with REACHED, `after` steps
    more and at least `min_s` seconds. What it saw is kept for the test.
    """

    def __init__(self, companion_port: int, mode: str, near: float = NEAR, min_s: float = 0.0, after: int = 2):
        self.mode, self.near, self.min_s, self.after = mode, near, min_s, after
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.companion = ("127.0.0.1", companion_port)
        self.sitl = None
        self.down = {"vehicle": mav.MAVLink(None), "companion": mav.MAVLink(None)}
        for d in self.down.values():
            d.robust_parsing = True
        self.dropping = False
        self.drop_at: float | None = None  # monotonic time the outage began
        self.restored_at: float | None = None
        self.first_dropped_step: int | None = None
        self.reach_step: int | None = None
        self.dropped = 0
        self.forwarded_steps: list[int] = []  # ETGOA_SENSOR steps that reached the companion
        self.from_companion: list[tuple[float, object]] = []  # (monotonic, message) forwarded to the vehicle
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="outage-relay", daemon=True)
        self._thread.start()

    def _decode(self, side: str, data: bytes) -> list:
        try:
            return [m for m in (self.down[side].parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        except Exception:
            return []

    def _drops(self, msgs) -> bool:
        if not self.dropping:
            return False
        return self.mode == "link" or not any(m.get_type() == "HEARTBEAT" for m in msgs)

    def _from_vehicle(self, msgs) -> None:
        now = time.monotonic()
        for m in msgs:
            if m.get_type() != "ETGOA_SENSOR":
                continue
            if self.restored_at is None and not self.dropping and m.goal >= 0:
                g = SPEC.goals[m.goal]
                if not m.flags & mav.ETGOA_SENSOR_FLAGS_REACHED and math.hypot(g.x - m.x, g.y - m.y) <= self.near:
                    self.dropping, self.drop_at, self.first_dropped_step = True, now, m.step
            elif self.dropping:
                if m.flags & mav.ETGOA_SENSOR_FLAGS_REACHED and self.reach_step is None:
                    self.reach_step = m.step
                over = self.reach_step is not None and m.step >= self.reach_step + self.after
                if (over and now - self.drop_at >= self.min_s) or now - self.drop_at > 60:
                    self.dropping, self.restored_at = False, now  # back with this very frame

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.05)
                if not ready:
                    continue
                data, addr = self.sock.recvfrom(65535)
            except OSError:
                continue
            if addr == self.companion:
                msgs = self._decode("companion", data)
                if self.sitl is None or self._drops(msgs):
                    self.dropped += 1
                    continue
                now = time.monotonic()
                self.from_companion.extend((now, m) for m in msgs)
                self._send(data, self.sitl)
            else:
                self.sitl = addr
                msgs = self._decode("vehicle", data)
                self._from_vehicle(msgs)
                if self._drops(msgs):
                    self.dropped += 1
                    continue
                self.forwarded_steps += [m.step for m in msgs if m.get_type() == "ETGOA_SENSOR"]
                self._send(data, self.companion)

    def _send(self, data: bytes, to) -> None:
        try:
            self.sock.sendto(data, to)
        except OSError:
            pass

    def sent_since(self, t: float) -> list:
        return [m for at, m in list(self.from_companion) if at >= t]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()


STEERING = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL", "SET_MODE",
            "MISSION_SET_CURRENT", "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"}


@pytest.mark.parametrize("mode", ["link", "frames"])
def test_an_outage_over_the_reach_still_ends_delivered(procs, mavgcs, mode):
    """link: no datagram for 4 s or more (link lost, restored, then the mission state);
    frames: heartbeats go through, the frames around the reach do not (a gap in the steps)."""
    onboard, gcs_port, ep = free_port(), free_port(), free_tcp_endpoint()
    watch = watch_listening(ep)
    gcs = mavgcs(gcs_port)
    relay = OutageRelay(onboard, mode, min_s=4.0 if mode == "link" else 0.0)
    try:
        companion = procs.companion(DEMO, onboard, "rover1", seed=SEED, zenoh=peer_connect(ep))
        procs.start("sitl", "sitl", DEMO, "--companion", f"udpout:127.0.0.1:{relay.port}",
                    "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--seed", SEED, "--speedup", SPEEDUP)
        wait_for(lambda: relay.restored_at, 90, "the outage over the reach, and its end")
        assert relay.reach_step is not None, "the outage ended without the rover reaching its goal"
        assert relay.reach_step not in relay.forwarded_steps  # the companion never got the reaching frame
        if mode == "link":
            assert relay.restored_at - relay.drop_at >= 4.0
        assert companion.wait(40) == 0, companion.output()
        out = companion.output()
        assert "outcome: delivered at A2 after step" in out, out
        watch.ended("rover1")  # (the exit does not wait for the last feed messages to arrive)

        kinds = [e["kind"] for e in watch.of("rover1", "event")]
        assert kinds == (["started", "link_lost", "link_restored", "delivered"] if mode == "link"
                         else ["started", "delivered"]), kinds
        delivered = _delivered_once(watch, gcs, 0.0)
        assert delivered["step"] > relay.reach_step
        telemetry = [t["step"] for t in watch.of("rover1", "telemetry")]
        assert relay.reach_step not in telemetry and telemetry[-1] == delivered["step"]
        # the finished vehicle was only asked about (its mission state, its mission), never steered
        sent = relay.sent_since(relay.restored_at)
        assert not [m for m in sent if m.get_type() in STEERING], [m.get_type() for m in sent]
        commands = {m.command for m in sent if m.get_type() in ("COMMAND_LONG", "COMMAND_INT")}
        assert commands <= {mav.MAV_CMD_REQUEST_MESSAGE}, commands
        _assert_finished_vehicle_left_alone(gcs, relay.restored_at)
        assert [m.seq for m in gcs.of("MISSION_ITEM_REACHED")] == [1]  # the one true arrival
    finally:
        relay.close()
        watch.close()
