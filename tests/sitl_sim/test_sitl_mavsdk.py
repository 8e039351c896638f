"""MAVSDK (4.x, the ctypes wrapper over libcmavsdk) accepts the SITL as an ArduPilot rover."""
import threading
import time

import pytest

from mission_specs.model.geo import GridFrame
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support import DEMO
from tests.support.sitl import goal_e7, mav

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)


def until(pred, timeout=10.0, step=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)  # MAVSDK's blocking getters have no wait-for-update; poll its cache
    raise AssertionError("condition not met in time")


@pytest.fixture
def mavsdk_gcs():
    mavsdk.log_subscribe(lambda level, message, file, line: True)  # keep its C++ log off stdout
    port = free_port()
    cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    m = mavsdk.Mavsdk(cfg)
    assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
    yield m, port
    m.destroy()
    mavsdk.log_unsubscribe()


def test_mavsdk_discovers_reads_position_missions_and_statustext(sitl, mavsdk_gcs):
    m, port = mavsdk_gcs
    s = sitl(DEMO, gcs_port=port)
    system = m.first_autopilot(15.0)
    assert system is not None and system.has_autopilot()
    assert system.autopilot_type() == mavsdk.Autopilot.ARDUPILOT
    assert system.vehicle_type() == mavsdk.Vehicle.ROVER
    assert system.get_system_id() == 1

    texts, lock = [], threading.Lock()
    telemetry = Telemetry(system)

    def on_text(t, _):
        with lock:
            texts.append(t.text)
    telemetry.subscribe_status_text(on_text)

    lat_e7, lon_e7 = GridFrame.from_spec(SPEC).cell_to_e7(*SPEC.world.start)
    pos = until(lambda: (p := telemetry.position()) and p.latitude_deg == p.latitude_deg and p)  # not NaN
    assert (round(pos.latitude_deg * 1e7), round(pos.longitude_deg * 1e7)) == (lat_e7, lon_e7)
    assert pos.absolute_altitude_m == pytest.approx(SPEC.world.origin_alt_m)

    mission = MissionRaw(system)
    items = [MissionItem(0, mav.MAV_FRAME_GLOBAL_INT, 16, 1, 1, 0, 0, 0, 0, lat_e7, lon_e7, 0.0, 0)]
    for i, g in enumerate(SPEC.goals):
        x, y = goal_e7(SPEC, i)
        items.append(MissionItem(i + 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1, 0, 0, 0, 0, x, y, 0.0, 0))
    mission.upload_mission(items)
    got = mission.download_mission()
    assert [(i.seq, i.command, i.x, i.y) for i in got] == [(i.seq, i.command, i.x, i.y) for i in items]

    # STATUSTEXT from the vehicle (an event) and one the companion sends (forwarded)
    assert s.companion.arm().result == 0
    s.companion.send(mav.MAVLink_statustext_message(mav.MAV_SEVERITY_INFO, b"companion says hello", 0, 0))
    until(lambda: {"Armed", "companion says hello"} <= set(texts))
    until(lambda: telemetry.armed())

