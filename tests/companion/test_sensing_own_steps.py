"""Own steps (companion/live/own_steps.py): a vehicle with only standard telemetry still gets grid steps:
one per cell entered, one per time-out while armed, republishes in between, a reboot restarts them."""
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from companion.live import plausibility as pl
from companion.live.frames import FrameKind, classify
from companion.live.own_steps import OwnSteps
from companion.sensing.virtual import VirtualSensing
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.agent_view import AgentView
from mission_specs.model.geo import GridFrame
from mission_specs import load_spec
from tests.support.e2e import DEMO

F = mav


class Clock:
    t = 100.0

    def __call__(self):
        return self.t


@pytest.fixture
def setup():
    view = AgentView.of(load_spec(DEMO))
    grid = GridFrame.from_spec(view)
    # one crater at (5, 3) radius 1.5, one dust zone at (20, 20)
    sensing = VirtualSensing([[5, 3, 1.5, 0], [20, 20, 2, 1]], view.vehicle.fov_radius)
    clock = Clock()
    return view, grid, OwnSteps(view, grid, sensing, 1.0, clock), clock


def gpi(grid, x, y, ms):
    lat, lon = grid.cell_to_e7(x, y)
    return mav.MAVLink_global_position_int_message(ms, lat, lon, 1600000, 0, 0, 0, 0, 0)


def test_a_step_per_new_cell_and_republishes_between(setup):
    view, grid, st, clock = setup
    f0 = st.on_position(gpi(grid, 0, 0, 10), None, False, 1)
    assert (f0.step, f0.x, f0.y, f0.hits) == (0, 0.0, 0.0, 0)
    assert st.on_position(gpi(grid, 0.2, 0.1, 20), None, False, 1) is f0  # same cell: the same step again
    assert pl.bears_out(f0, f0, pl.Limits.of(view))  # the republish bears out an episode's first frame
    f1 = st.on_position(gpi(grid, 1, 0, 30), None, True, 1)
    assert f1.step == 1 and f1.flags & F.ETGOA_SENSOR_FLAGS_ARMED
    f3 = st.on_position(gpi(grid, 2, 1, 40), None, True, 1)  # two cells at once: two steps
    assert f3.step == 3
    assert pl.inconsistent(f3, pl.History(f1.step, f1.x, f1.y, f1.hits), pl.Limits.of(view)) is None
    # LOCAL_POSITION_NED too: north = y metres, east = x metres
    cs = view.world.cell_size_m
    f4 = st.on_position(mav.MAVLink_local_position_ned_message(50, 1 * cs, 3 * cs, 0, 0, 0, 0), None, True, 1)
    assert (f4.step, f4.x, f4.y) == (4, 3.0, 1.0)


def test_timeout_steps_only_while_armed(setup):
    view, grid, st, clock = setup
    f0 = st.on_position(gpi(grid, 0, 0, 10), None, False, 1)
    clock.t += 5
    assert st.on_position(gpi(grid, 0, 0, 20), None, False, 1) is f0  # disarmed: no budget spent
    f1 = st.on_position(gpi(grid, 0, 0, 30), None, True, 1)
    assert f1.step == 1
    clock.t += 0.5
    assert st.on_position(gpi(grid, 0, 0, 40), None, True, 1) is f1
    clock.t += 0.6
    assert st.on_position(gpi(grid, 0, 0, 50), None, True, 1).step == 2


def test_hits_reached_broken_and_over(setup):
    view, grid, st, clock = setup
    st.on_position(gpi(grid, 4, 1, 10), None, True, 1)
    f = st.on_position(gpi(grid, 5, 3, 20), None, True, 1)  # into the crater
    assert f.hits == 1 and f.flags & F.ETGOA_SENSOR_FLAGS_CRATER_HIT
    assert f.reading.craters == 1 and f.craters == 1
    for i in range(view.vehicle.breaking_hits - 1):
        clock.t += 1.0
        f = st.on_position(gpi(grid, 5, 3, 30 + i), None, True, 1)
    assert f.hits == view.vehicle.breaking_hits and f.flags & F.ETGOA_SENSOR_FLAGS_BROKEN
    st.reset()
    gx, gy = view.goal_table.cell(0)
    st.on_position(gpi(grid, gx - 3, gy, 10), 0, True, 1)
    assert not st.on_position(gpi(grid, gx - 3, gy, 11), 0, True, 1).flags & F.ETGOA_SENSOR_FLAGS_REACHED
    f = st.on_position(gpi(grid, gx - 1, gy, 20), 0, True, 1)
    assert f.flags & F.ETGOA_SENSOR_FLAGS_REACHED  # within reach of the confirmed goal
    assert not st.on_position(gpi(grid, gx - 1, gy + 1, 30), None, True, 1).flags & F.ETGOA_SENSOR_FLAGS_REACHED
    st.reset()
    st.on_position(gpi(grid, 0, 0, 10), None, True, 1)
    st.frame.step = view.episode.steps - 1
    assert st.on_position(gpi(grid, 1, 0, 20), None, True, 1).flags & F.ETGOA_SENSOR_FLAGS_EPISODE_OVER


def test_a_clock_that_runs_back_restarts_the_steps(setup):
    view, grid, st, clock = setup
    st.on_position(gpi(grid, 0, 0, 5000), None, True, 1)
    f = st.on_position(gpi(grid, 3, 0, 9000), None, True, 1)
    assert f.step == 3
    g = st.on_position(gpi(grid, 0, 0, 100), None, False, 1)  # rebooted vehicle, back home
    assert g.step == 0 and g.hits == 0
    assert classify(g.step, g.time_boot_ms, f.step, 9000) == FrameKind.REBOOT


def test_positions_that_are_not_positions(setup):
    view, grid, st, clock = setup
    assert st.on_position(mav.MAVLink_global_position_int_message(1, 0, 0, 0, 0, 0, 0, 0, 0), None, True, 1) is None
    assert st.on_position(mav.MAVLink_local_position_ned_message(1, float("nan"), 0, 0, 0, 0, 0), None, True, 1) is None
    assert st.on_position(mav.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3), None, True, 1) is None
    f = st.on_position(mav.MAVLink_local_position_ned_message(1, 1e12, -1e12, 0, 0, 0, 0), None, True, 1)
    assert (f.x, f.y) == (0.0, view.world.height - 1.0)  # clipped to the grid
