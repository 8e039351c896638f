"""Lockstep: runs over MAVLink are a function of spec, seed and commands, and equal the in-process world."""
import pytest

from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from sitl_sim.world import DeliveryWorld
from tests.support import DEMO
from tests.support.sitl import goal_e7, mav, run_lockstep, waypoint

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)
LOST: list = []  # what the lossy run dropped (to prove it dropped something)
SEED = 8  # with demo.toml: reaches A1 without breaking (seed 7 breaks; both are used below)


def drive_to_goal(sitl, seed, goal=0, lossy=False, steps=200):
    s = sitl(DEMO, "--lockstep", "--speedup", 0, "--seed", seed)
    c = s.companion
    assert c.upload([waypoint(0, 0, 0), waypoint(1, *goal_e7(SPEC, goal))]).type == 0
    assert c.set_mode(10).result == 0
    assert c.arm().result == 0
    lose_ack = lambda step: False  # noqa: E731
    if lossy:  # lose a tenth of the step telemetry and of our acks, deterministically
        import random
        rng = random.Random(seed)
        def lose(_):
            hit = rng.random() < 0.1
            LOST.append(hit)
            return hit
        c.drop = lambda m: m.get_type() in ("ETGOA_SENSOR", "ETGOA_DETECTIONS") and lose(m)
        lose_ack = lose
    frames = run_lockstep(c, steps, lose_ack=lose_ack)
    return frames, s.companion.texts()  # the companion reads all along; the idle GCS socket may overflow


def test_same_seed_same_telemetry_and_equal_to_the_in_process_world(sitl):
    a, texts_a = drive_to_goal(sitl, SEED)
    b, texts_b = drive_to_goal(sitl, SEED)
    assert a == b
    assert texts_a == texts_b  # events in the same order
    assert "Reached goal A1 (waypoint 1)" in texts_a and "Mission complete" in texts_a
    assert len(a) == SPEC.episode.steps + 1  # steps 0..100: after the goal it held to the last step
    assert {f[1:3] for f in a[-5:]} == {a[-1][1:3]}  # holding: no motion
    c, _ = drive_to_goal(sitl, 7)  # this seed breaks the vehicle on the way
    assert c != a and c[-1][6] & mav.ETGOA_SENSOR_FLAGS_BROKEN and c[-1][5] == SPEC.vehicle.breaking_hits

    world = DeliveryWorld(SPEC, spec_policies(SPEC))
    obs = world.reset(SEED)
    expected = [(obs.step, obs.x, obs.y, obs.craters, obs.dust, obs.hits)]
    while not world.done:
        obs = world.step(0)
        expected.append((obs.step, obs.x, obs.y, obs.craters, obs.dust, obs.hits))
    got = [f[:6] for f in a[:len(expected)]]
    assert got == expected
    reached_at = expected[-1][0]
    assert a[reached_at][6] & mav.ETGOA_SENSOR_FLAGS_REACHED
    # detections equal the world's, hazard by hazard
    kinds = {"crater": 0, "dust": 1}
    assert a[reached_at][8] == tuple((kinds[h.kind], h.x, h.y, h.r) for h in obs.detections)


def test_vehicle_waits_for_the_ack_and_republishes_the_frame(sitl):
    s = sitl(DEMO, "--lockstep", "--speedup", 0)
    c = s.companion
    assert c.arm().result == 0
    first = c.wait("ETGOA_SENSOR")
    # no ack: the same step comes again (every 0.2 s), never the next one
    again = [c.wait("ETGOA_SENSOR", timeout=1).step for _ in range(3)]
    assert again == [first.step] * 3 and first.flags & mav.ETGOA_SENSOR_FLAGS_LOCKSTEP
    c.wait("HEARTBEAT")  # heartbeats keep flowing while the clock waits
    c.send(mav.MAVLink_etgoa_step_ack_message(1, 1, first.step + 5))  # not the step it waits for
    assert c.wait("ETGOA_SENSOR", timeout=1).step == first.step
    c.send(mav.MAVLink_etgoa_step_ack_message(1, 1, first.step))
    assert c.wait("ETGOA_SENSOR", lambda m: m.step != first.step, timeout=1).step == first.step + 1


def test_lost_frames_and_acks_neither_stall_nor_change_the_run(sitl):
    reference, _ = drive_to_goal(sitl, SEED)
    lossy, _ = drive_to_goal(sitl, SEED, lossy=True, steps=30)  # each loss costs a 0.2 s resend
    assert lossy == reference[:30]
    assert sum(LOST) >= 5
