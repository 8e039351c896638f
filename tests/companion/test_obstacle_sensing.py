"""`--sensing obstacle`: OBSTACLE_DISTANCE / DISTANCE_SENSOR -> rays -> crater map -> the counts the SI compares.

The sweeps are the SITL's own (sitl_sim/rangefinder.py + the OBSTACLE_DISTANCE it builds), packed
and decoded by pymavlink as on a link, so the geometry is checked against the producer, not
against a copy of the consumer's formulas."""
import math

import numpy as np
import pytest

from companion.sensing import SOURCES, make_sensing
from companion.sensing.obstacle import ObstacleSensing
from companion.sensing.obstacle_map import ObstacleMap
from companion.sensing.ranges import parse_distance_sensor, parse_obstacle_distance
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs import load_spec
from mission_specs.model.chart import a_priori_map
from mission_specs.model.agent_view import AgentView
from mission_specs.model.kernel import detections
from sitl_sim.sensing import sweep_messages
from tests.support.e2e import DEMO

TX = mav.MAVLink(None, srcSystem=1, srcComponent=1)


def wire(m):
    """m as the companion receives it: packed, then decoded."""
    return mav.MAVLink(None).decode(bytearray(m.pack(TX)))


def sweep(hazards, x, y, heading, spec):
    return [wire(m) for m in sweep_messages(spec, np.asarray(hazards, float), x, y, heading, 1000)]


def od(distances=None, increment=5, increment_f=0.0, lo=0, hi=2000, frame=mav.MAV_FRAME_BODY_FRD, offset=0.0):
    d = [hi + 1] * 72 if distances is None else distances
    return wire(mav.MAVLink_obstacle_distance_message(0, 0, d, increment, lo, hi, increment_f, offset, frame))


@pytest.fixture(scope="module")
def demo():
    spec = load_spec(DEMO)
    return spec, AgentView.of(spec)


def _chart0():
    """The demo's a-priori map of episode 0 (the truth side draws it; the agent is handed it)."""
    return a_priori_map(load_spec(DEMO), 0)


def test_obstacle_is_a_source():
    assert "obstacle" in SOURCES


def test_a_body_frame_sweep_is_turned_by_the_heading():
    """A crater 6 cells east of a rover facing east is straight ahead (ray 0); facing north, it is at 90 deg."""
    ahead = [2000 + 1] * 72
    ahead[0] = 800  # 8 m = 4 cells of 2 m
    s = parse_obstacle_distance(od(ahead), heading_deg=90.0, cell_size_m=2.0)
    i = int(np.flatnonzero(np.isfinite(s.ranges))[0])
    assert s.bearings[i] == pytest.approx(90.0) and s.ranges[i] == pytest.approx(4.0)
    north = parse_obstacle_distance(od(ahead, frame=mav.MAV_FRAME_GLOBAL), heading_deg=90.0, cell_size_m=2.0)
    assert north.bearings[np.isfinite(north.ranges)][0] == pytest.approx(0.0)  # north-aligned: heading unused


def test_unknown_and_out_of_range_elements_are_skipped_max_plus_one_is_free():
    d = [65535] * 72
    d[0], d[1], d[2], d[3] = 2001, 500, 3000, 0  # free, a hit, beyond max+1 (not a measurement), touching
    s = parse_obstacle_distance(od(d), 0.0, 2.0)
    assert len(s.ranges) == 3
    assert math.isinf(s.ranges[0]) and s.ranges[1] == pytest.approx(2.5) and s.ranges[2] == 0.0
    assert s.max_cells == pytest.approx(10.0)


@pytest.mark.parametrize("bad, why", [
    (dict(increment=0, increment_f=0.0), "increment"),
    (dict(increment_f=float("nan")), "increment_f"),
    (dict(increment_f=float("inf")), "increment_f"),
    (dict(offset=float("nan")), "angle_offset"),
    (dict(lo=0, hi=0), "max_distance"),
    (dict(lo=500, hi=100), "max_distance"),
    (dict(distances=[65535] * 72), "no element"),
    (dict(frame=99), "frame"),
])
def test_malformed_sweeps_are_refused_with_a_reason(bad, why):
    with pytest.raises(ValueError, match=why):
        parse_obstacle_distance(od(**bad), 0.0, 2.0)


def test_a_body_sweep_before_any_heading_is_refused():
    with pytest.raises(ValueError, match="heading"):
        parse_obstacle_distance(od(), None, 2.0)


def test_distance_sensor_yaw_is_clockwise_from_the_front():
    m = wire(mav.MAVLink_distance_sensor_message(0, 10, 1000, 400, 0, 7, mav.MAV_SENSOR_ROTATION_YAW_90, 255))
    s = parse_distance_sensor(m, 180.0, 2.0)
    assert s.bearings[0] == pytest.approx(270.0) and s.ranges[0] == pytest.approx(2.0)  # right of a rover facing south: west
    far = wire(mav.MAVLink_distance_sensor_message(0, 10, 1000, 1000, 0, 7, mav.MAV_SENSOR_ROTATION_NONE, 255))
    assert math.isinf(parse_distance_sensor(far, 0.0, 2.0).ranges[0])
    down = wire(mav.MAVLink_distance_sensor_message(0, 10, 1000, 400, 0, 7, mav.MAV_SENSOR_ROTATION_PITCH_270, 255))
    with pytest.raises(ValueError, match="horizontal"):
        parse_distance_sensor(down, 0.0, 2.0)


def _map_from(spec, hazards, x, y, heading, prior=None):
    m = ObstacleMap(np.empty((0, 4)) if prior is None else prior, 2.0)
    att, scan = sweep(hazards, x, y, heading, spec)
    sw = parse_obstacle_distance(scan, math.degrees(att.yaw) % 360, spec.world.cell_size_m)
    m.update(x, y, sw.bearings, sw.ranges, np.full(len(sw.ranges), sw.max_cells))
    return m


@pytest.mark.parametrize("heading", [0.0, 90.0, 180.0, 270.0])
def test_a_lone_crater_is_found_where_it_is_whatever_the_heading(demo, heading):
    spec, _ = demo
    m = _map_from(spec, [(30.0, 24.0, 2.0, 0)], 25, 20, heading)
    assert len(m.hazards) == 1
    assert m.hazards[0, :2] == pytest.approx([30.0, 24.0], abs=0.05)


def test_a_wrong_heading_puts_it_elsewhere(demo):
    """The check above can fail: the sweep turned by the wrong heading lands the crater elsewhere."""
    spec, _ = demo
    att, scan = sweep([(30.0, 24.0, 2.0, 0)], 25, 20, 90.0, spec)
    sw = parse_obstacle_distance(scan, 0.0, spec.world.cell_size_m)  # told north, the rover faces east
    m = ObstacleMap(np.empty((0, 4)), 2.0)
    m.update(25, 20, sw.bearings, sw.ranges, np.full(len(sw.ranges), sw.max_cells))
    assert len(m.hazards) and np.hypot(*(m.hazards[0, :2] - [30.0, 24.0])) > 3


def test_the_truth_as_prior_is_confirmed_and_a_crater_that_is_gone_is_contradicted(demo):
    spec, view = demo
    truth = _chart0()
    x, y = 25, 20
    m = _map_from(spec, truth, x, y, 0.0, prior=truth)
    assert (m.removed, m.added) == (0, 0)  # every hit lies on a believed rim, no ray crosses a believed crater
    ghost = np.vstack([truth, [(x + 5.0, y, 2.0, 0)]])  # believed, but the rays pass through it
    m = _map_from(spec, truth, x, y, 0.0, prior=ghost)
    assert m.removed == 1 and not any(np.allclose(h[:2], (x + 5.0, y)) for h in m.hazards)


def test_hidden_craters_and_dust_stay_as_believed(demo):
    """A crater behind another is not contradicted (no ray reaches it), nor dust (not an obstacle)."""
    spec, _ = demo
    front, hidden, dust = (30.0, 20.0, 2.0, 0), (34.5, 20.0, 2.0, 0), (20.0, 26.0, 2.0, 1)
    m = _map_from(spec, [front], 25, 20, 90.0, prior=np.array([front, hidden, dust]))
    assert m.removed == 0 and len(m.hazards) == 3


def _plugin(view, clock=lambda: 0.0):
    return ObstacleSensing(view, _chart0(), clock=clock)


def test_the_reading_equals_the_dialect_rule_on_the_truth(demo):
    """With the SITL's sweep of the a-priori world, the reading is exactly the dialect's detections."""
    spec, view = demo
    truth = _chart0()
    for (x, y, heading) in [(10, 10, 0.0), (25, 20, 90.0), (14, 35, 180.0), (38, 42, 270.0)]:
        s = _plugin(view)
        for m in sweep(truth, x, y, heading, spec):
            s.on_message(m)
        r = s.read(1, x, y)
        want = detections(truth, x, y, view.vehicle.fov_radius)
        key = lambda h: (h.kind, h.x, h.y, h.r)  # noqa: E731
        assert sorted(map(key, r.detections)) == sorted(map(key, want))
        assert r.craters == sum(h.kind == "crater" for h in want) and r.dust == len(want) - r.craters


def test_a_new_crater_is_sensed_and_counted(demo):
    spec, view = demo
    truth = _chart0()
    x, y = 25, 20
    world = np.vstack([truth, [(x + 4.0, y - 3.0, 2.0, 0)]])
    s = _plugin(view)
    before = s.read(0, x, y).craters
    for m in sweep(world, x, y, 0.0, spec):
        s.on_message(m)
    after = s.read(1, x, y)
    assert after.craters == before + 1
    assert any(np.hypot(h.x - (x + 4.0), h.y - (y - 3.0)) < 0.1 for h in after.detections)


def test_a_sweep_is_used_once_and_not_when_stale(demo):
    spec, view = demo
    now = [0.0]
    s = _plugin(view, clock=lambda: now[0])
    for m in sweep(np.array([(30.0, 20.0, 2.0, 0)]), 25, 20, 0.0, spec):
        s.on_message(m)
    s.read(1, 25, 20)
    assert (s.used, s.empty_reads) == (1, 0)
    s.read(2, 26, 20)
    assert s.empty_reads == 1  # the same sweep is not folded in again at another pose
    for m in sweep(np.array([(30.0, 20.0, 2.0, 0)]), 26, 20, 0.0, spec):
        s.on_message(m)
    now[0] = 5.0
    s.read(3, 26, 20)
    assert s.empty_reads == 2


def test_hostile_messages_are_dropped_and_counted_never_raised(demo):
    spec, view = demo
    s = _plugin(view)
    s.on_message(wire(mav.MAVLink_attitude_message(0, 0, 0, 0.0, 0, 0, 0)))
    for m in [od(increment=0), od(increment_f=float("nan")), od([0] * 72, lo=0, hi=0), od(frame=7),
              wire(mav.MAVLink_obstacle_distance_message(0, 0, [0] * 72, 0, 0, 0, 0.0, 0.0, 0)),
              wire(mav.MAVLink_distance_sensor_message(0, 10, 5, 3, 0, 1, 0, 255)),
              wire(mav.MAVLink_distance_sensor_message(0, 0, 100, 50, 0, 1, 99, 255))]:
        s.on_message(m)
    assert s.dropped == {"OBSTACLE_DISTANCE": 5, "DISTANCE_SENSOR": 2}
    assert s.received == 0
    r = s.read(0, 10, 10)
    assert r.detections == make_sensing("virtual", view, _chart0()).read(0, 10, 10).detections  # the prior stands


def test_made_up_sensor_ids_cannot_grow_the_table(demo):
    _, view = demo
    s = _plugin(view)
    s.on_message(wire(mav.MAVLink_attitude_message(0, 0, 0, 0.0, 0, 0, 0)))
    for i in range(200):
        s.on_message(wire(mav.MAVLink_distance_sensor_message(0, 10, 1000, 400, 0, i, 0, 255)))
    assert len(s.sweeps) == 32 and s.dropped["DISTANCE_SENSOR"] == 200 - 32


@pytest.mark.parametrize("heading", [0.0, 90.0, 180.0, 270.0])
def test_a_crater_touching_the_rover_is_met_at_zero_and_stays(demo, heading):
    """A centre exactly r from the rover's cell is outside the crater (distance < r is inside) with its
    rim through the rover: the rays into it stop at 0 rather than pass through it (a rounding once
    made them free, and the crater was refuted and re-fitted off its place: seed 51 of the static world)."""
    spec, _ = demo
    touching = (22.0, 33.0, 2.0, 0)
    att, scan = sweep([touching], 22, 31, heading, spec)
    assert 0 in list(scan.distances)
    m = _map_from(spec, [touching], 22, 31, heading, prior=np.array([touching]))
    assert (m.removed, m.added) == (0, 0)


def test_own_steps_of_a_standard_vehicle_sense_through_the_sweep_with_the_gpi_heading(demo):
    """A vehicle without ETGOA frames: the heading from GLOBAL_POSITION_INT.hdg (no ATTITUDE), the sweep
    before the position report, and the own step made from that report carries the new crater."""
    from companion.live.own_steps import OwnSteps
    from mission_specs.model.geo import GridFrame

    spec, view = demo
    grid = GridFrame.from_spec(view)
    s = _plugin(view)
    st = OwnSteps(view, grid, s, 1.0, lambda: 0.0)
    x, y = 25, 20
    prior = _chart0()
    world = np.vstack([prior, [(x - 4.0, y + 3.0, 2.0, 0)]])
    lat, lon = grid.cell_to_e7(x, y)
    s.on_message(wire(mav.MAVLink_global_position_int_message(0, lat, lon, 0, 0, 0, 0, 0, 27000)))  # facing west
    _att, scan = sweep(world, x, y, 270.0, spec)
    s.on_message(scan)
    f = st.on_position(wire(mav.MAVLink_global_position_int_message(10, lat, lon, 0, 0, 0, 0, 0, 27000)), None, True, 1)
    want = detections(prior, x, y, view.vehicle.fov_radius)
    assert f.reading.craters == sum(h.kind == "crater" for h in want) + 1
    assert any(np.hypot(h.x - (x - 4.0), h.y - (y + 3.0)) < 0.1 for h in f.reading.detections)


def test_distance_sensors_refute_and_find_along_their_axes(demo):
    """Two sonars on a rover facing north at (25, 20): the front one (YAW_NONE) reads nothing within 10 m
    through a crater the map believed 3 cells ahead; the right one (YAW_90) reads 4 m to a rim, whose
    crater the lone-hit rule puts r beyond it, due east."""
    spec, view = demo
    s = ObstacleSensing(view, _chart0(), clock=lambda: 0.0)
    s.map = ObstacleMap(np.array([(25.0, 23.0, 2.0, 0)]), 2.0)
    s.on_message(wire(mav.MAVLink_attitude_message(0, 0, 0, 0.0, 0, 0, 0)))
    s.on_message(wire(mav.MAVLink_distance_sensor_message(0, 10, 1000, 1000, 0, 1, mav.MAV_SENSOR_ROTATION_NONE, 255)))
    s.on_message(wire(mav.MAVLink_distance_sensor_message(0, 10, 1000, 400, 0, 2, mav.MAV_SENSOR_ROTATION_YAW_90, 255)))
    r = s.read(1, 25, 20)
    assert s.map.removed == 1 and s.map.added == 1
    assert [(h.kind, round(h.x, 6), round(h.y, 6)) for h in r.detections] == [("crater", 29.0, 20.0)]
