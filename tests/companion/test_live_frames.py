"""The pure parts of the live companion: the frame classifier's whole table, plausibility, the restart witness."""
import math

import pytest

from companion.live import plausibility as pl
from companion.live.episode_state import RestartWitness
from companion.live.frames import REORDER_MS, FrameKind, classify
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.agent_view import AgentView
from mission_specs import load_spec
from tests.support import DEMO

F = mav


@pytest.mark.parametrize("step, clock, last_step, newest, kind", [
    (0, 100, -1, None, FrameKind.NEXT),  # the first frame ever
    (7, 100, -1, 50, FrameKind.NEXT),  # a companion joining on the way
    (6, 2000, 5, 1900, FrameKind.NEXT),  # the next step
    (9, 2000, 5, 1900, FrameKind.NEXT),  # a later step (real time: frames missed)
    (5, 2100, 5, 1900, FrameKind.REPUBLISH),  # the step just handled, published again
    (5, 1900, 5, 1900, FrameKind.REPUBLISH),
    (0, 2100, 5, 1900, FrameKind.NEW_EPISODE),  # an earlier step with a newer clock: same boot, new episode
    (3, 1800, 5, 1900, FrameKind.LATE_DUPLICATE),  # an earlier step with an older clock
    (3, 1900 - REORDER_MS, 5, 1900, FrameKind.LATE_DUPLICATE),  # just inside the reorder window
    (0, 1900 - REORDER_MS - 1, 5, 1900, FrameKind.REBOOT),  # the clock went back: rebooted
    (9, 10, 5, 1900, FrameKind.REBOOT),  # whatever the step
    (5, 10, 5, 1900, FrameKind.REBOOT),
])
def test_classify_covers_the_documented_table(step, clock, last_step, newest, kind):
    assert classify(step, clock, last_step, newest) is kind
    assert kind.restart == (kind in (FrameKind.REBOOT, FrameKind.NEW_EPISODE))


VIEW = AgentView.of(load_spec(DEMO))
LIM = pl.Limits.of(VIEW)


def sensor(step=1, x=10.0, y=10.0, hits=0, flags=F.ETGOA_SENSOR_FLAGS_LOCKSTEP, n=0, craters=None, dust=0):
    craters = n - dust if craters is None else craters
    return mav.MAVLink_etgoa_sensor_message(1000 + step, step, x, y, craters, dust, hits, n, flags, 0)


@pytest.mark.parametrize("kw", [{"x": math.nan}, {"y": math.inf}, {"x": -50.0}, {"y": 1e9}, {"x": 3.4e38},
                                {"step": 10 ** 6}, {"hits": VIEW.vehicle.breaking_hits + 1}])
def test_values_out_of_the_documented_ranges_are_refused(kw):
    assert pl.out_of_range(sensor(**kw), LIM)
    assert pl.out_of_range(sensor(), LIM) is None


def test_a_next_frame_must_follow_from_the_history():
    h = pl.History(last_step=4, x=10.0, y=10.0, hits=2, lockstep=True)
    assert pl.inconsistent(sensor(5, 11.0, 10.0, hits=3), h, LIM) is None
    assert "advances by one" in pl.inconsistent(sensor(6, 11.0, 10.0, hits=2), h, LIM)
    assert "hits" in pl.inconsistent(sensor(5, 10.0, 10.0, hits=1), h, LIM)  # hits never shrink
    assert "hits" in pl.inconsistent(sensor(5, 10.0, 10.0, hits=4), h, LIM)  # one hit per step at most
    assert "moved" in pl.inconsistent(sensor(5, 20.0, 10.0, hits=2), h, LIM)  # one cell per step
    realtime = pl.History(4, 10.0, 10.0, 2, lockstep=False)
    assert pl.inconsistent(sensor(8, 13.0, 10.0, hits=3, flags=0), realtime, LIM) is None  # gaps in real time
    assert pl.inconsistent(sensor(0), pl.History(), LIM) is None  # nothing to contradict


def test_a_delivery_needs_the_goal_within_reach_and_a_break_the_breaking_hits():
    g = 0
    gx, gy = VIEW.goal_table.xy[g]
    assert pl.reach_plausible(sensor(x=gx, y=gy), g, VIEW, LIM)
    assert not pl.reach_plausible(sensor(x=gx + VIEW.world.reach_radius + 2 + LIM.margin, y=gy), g, VIEW, LIM)
    assert not pl.reach_plausible(sensor(x=gx, y=gy), None, VIEW, LIM)
    b = VIEW.vehicle.breaking_hits
    h = pl.History(4, 10.0, 10.0, b - 1, True)
    hit = F.ETGOA_SENSOR_FLAGS_BROKEN | F.ETGOA_SENSOR_FLAGS_CRATER_HIT
    assert pl.break_plausible(sensor(5, hits=b, flags=hit), h, LIM)
    assert not pl.break_plausible(sensor(5, hits=0, flags=hit), h, LIM)  # "broken after 5 hits" at 0 hits
    assert not pl.break_plausible(sensor(5, hits=b, flags=F.ETGOA_SENSOR_FLAGS_BROKEN), h, LIM)  # no hit now
    # nothing seen of the episode yet: equal frames may both be forged, the heartbeat must agree
    first = pl.History()
    assert not pl.break_plausible(sensor(5, hits=b, flags=hit), first, LIM)
    assert not pl.break_plausible(sensor(5, hits=b, flags=hit), first, LIM, vehicle_critical=False)
    assert pl.break_plausible(sensor(5, hits=b, flags=F.ETGOA_SENSOR_FLAGS_BROKEN), first, LIM, vehicle_critical=True)
    assert not pl.break_plausible(sensor(5, hits=b - 1, flags=hit), first, LIM, vehicle_critical=True)


def test_a_restart_needs_a_second_frame_and_a_disarmed_heartbeat_after_the_claim():
    w = RestartWitness(step=0, clock_ms=100, since=10.0)
    assert not w.proven(last_heartbeat=11.0, armed=False)  # one frame never decides
    assert w.same_claim(0, 300) and not w.same_claim(0, 50)
    w.frames += 1
    assert not w.proven(last_heartbeat=9.0, armed=False)  # no heartbeat since the claim
    assert not w.proven(last_heartbeat=11.0, armed=True)  # the vehicle still drives: no restart
    assert w.proven(last_heartbeat=11.0, armed=False)


@pytest.mark.parametrize("counts, why", [((65535, 65535, 0), "in view"), ((0, 0, 1024), "detections"),
                                         ((200, 100, 256), "in view"), ((3, 1, 5), "but 5 detections")])
def test_counts_no_field_of_view_holds_are_implausible(counts, why):
    craters, dust, n = counts
    assert why in pl.counts_implausible(sensor(craters=craters, dust=dust, n=n))
    assert pl.counts_implausible(sensor(craters=200, dust=56, n=pl.MAX_DETECTIONS)) is None  # the cap itself


def test_a_frame_whose_detections_contradict_its_counts_is_caught():
    from mission_specs import Hazard
    two = (Hazard("crater", 1.0, 1.0, 2.0), Hazard("dust", 2.0, 2.0, 2.0))
    assert pl.detections_disagree(sensor(craters=1, dust=1, n=2), two) is None
    assert "1 crater detections" in pl.detections_disagree(sensor(craters=2, dust=0, n=2), two)
    assert pl.detections_disagree(sensor(craters=2, dust=0, n=2), two[:1]) is None  # a malformed entry: unknown
