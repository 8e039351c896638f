"""The rover, sent over MAVLink to each goal of the demo spec, reaches it, meeting craters and dust."""
import pytest

from mission_specs import load_spec
from tests.support import DEMO
from tests.support.sitl import goal_e7, mav, run_lockstep, waypoint

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)


def test_mission_through_every_demo_goal(sitl):
    s = sitl(DEMO, "--lockstep", "--speedup", 0, "--seed", 3)
    c = s.companion
    # survive the trip and have time for it: the paper's episode is one delivery of 100 steps
    assert c.param_set("SIM_BREAK_HITS", 10_000, mav.MAV_PARAM_TYPE_INT32).param_value == 10_000
    assert c.param_set("SIM_EP_STEPS", 2_000, mav.MAV_PARAM_TYPE_INT32).param_value == 2_000
    items = [waypoint(0, 0, 0)] + [waypoint(i + 1, *goal_e7(SPEC, i)) for i in range(len(SPEC.goals))]
    assert c.upload(items).type == mav.MAV_MISSION_ACCEPTED
    assert c.set_mode(10).result == 0 and c.arm().result == 0
    frames = run_lockstep(c, 2_000, stop=lambda f: f[0] > 0 and f[7] == -1)  # no goal drives: mission over
    history = c.drain()
    reached = [m.seq for m in history if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2, 3]
    texts = [m.text for m in history if m.get_type() == "STATUSTEXT"]
    for g in SPEC.goals:
        assert any(t.startswith(f"Reached goal {g.name}") for t in texts)
    assert "Mission complete" in texts
    # hazards on the way: hits and dust, as STATUSTEXT, NAMED_VALUE_INT, and the sensor frames
    assert any(t.startswith("Crater hit ") for t in texts) and "Entered dust" in texts
    hits = [m.value for m in history if m.get_type() == "NAMED_VALUE_INT" and m.name == "HITS"]
    assert max(hits) == frames[-1][5] > 0
    assert any(f[6] & mav.ETGOA_SENSOR_FLAGS_IN_DUST for f in frames)
    assert any(f[6] & mav.ETGOA_SENSOR_FLAGS_CRATER_HIT for f in frames)
    counts = [m.value for m in history if m.get_type() == "NAMED_VALUE_INT" and m.name == "CRATERS"]
    assert max(counts) > 0 and max(len(f[8]) for f in frames) >= max(counts)
    # the goal whose policy drove each step, in order: A1's, then A2's, then A3's
    order = [f[7] for f in frames if f[7] != -1]
    assert [g for i, g in enumerate(order) if i == 0 or order[i - 1] != g] == [0, 1, 2]
