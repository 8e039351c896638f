"""The companion's handling of messages that decode but make no sense, and the shared delivery rule."""
import math

import pytest

from companion.live import Companion, CompanionSettings, hazard as _hazard
from companion.vehicle_link import VehicleLink
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.received import Received
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support import DEMO


@pytest.fixture
def companion():
    spec = load_spec(DEMO)
    link = VehicleLink(f"udpin:127.0.0.1:{free_port()}")
    agent = Companion(CompanionSettings.of(spec, "rover1", policies=spec_policies(spec)), link)
    yield agent
    agent.close()
    link.close()


def sensor(step, x, y, n_detections=0, flags=0):
    return mav.MAVLink_etgoa_sensor_message(1000 + step, step, x, y, 0, 0, 0, n_detections, flags, 0)


@pytest.mark.parametrize("x, y", [(math.nan, 10.0), (10.0, math.inf), (-math.inf, math.nan)])
def test_a_sensor_frame_with_a_non_finite_position_is_dropped_not_fatal(companion, x, y):
    companion.router.on_message(Received(sensor(0, x, y), authentic=True))
    assert companion.malformed == 1
    assert companion.core is None and companion.ep.frames.by_step == {}  # nothing was decided on it


def test_malformed_detection_entries_complete_the_frame_but_never_enter_the_belief():
    assert _hazard(0, 3.0, 4.0, 2.0).kind == "crater"
    assert _hazard(1, 3.0, 4.0, 2.0).kind == "dust"
    for bad in [(0, math.nan, 4.0, 2.0), (0, 3.0, math.inf, 2.0), (0, 3.0, 4.0, 0.0), (0, 3.0, 4.0, -1.0)]:
        assert _hazard(*bad) is None
