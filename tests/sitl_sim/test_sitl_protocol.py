"""pymavlink against a real SITL process: heartbeat, commands, modes, params, streams, routing, tlog."""
import subprocess
import sys
import time

import pytest

from tests.support import DEMO, STATIC
from tests.support.sitl import mav

pytestmark = pytest.mark.integration


def test_heartbeat_is_an_ardupilot_rover_on_component_1(sitl):
    s = sitl(DEMO, "--sysid", 3, sysid=3)
    hb = s.gcs.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 3)
    assert hb.get_srcComponent() == 1
    assert (hb.type, hb.autopilot, hb.custom_mode) == (mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 4)
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    # 1 Hz: two more heartbeats take about two seconds
    s.gcs.flush()
    t0 = time.monotonic()
    s.gcs.wait("HEARTBEAT")
    s.gcs.wait("HEARTBEAT")
    assert 0.8 < time.monotonic() - t0 < 2.6


def test_arm_and_every_mode_acknowledged_and_announced(sitl):
    s = sitl(DEMO)
    c = s.gcs
    assert c.arm().result == mav.MAV_RESULT_ACCEPTED
    hb = c.wait("HEARTBEAT", lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    for mode in (0, 15, 11, 4):
        assert c.set_mode(mode).result == mav.MAV_RESULT_ACCEPTED
        c.wait("HEARTBEAT", lambda m, mode=mode: m.custom_mode == mode)
    # AUTO without a mission is refused, with a reason
    assert c.set_mode(10).result == mav.MAV_RESULT_FAILED
    c.wait("STATUSTEXT", lambda m: "no mission" in m.text)
    # an unknown mode number is denied; so is a mode without CUSTOM_MODE_ENABLED
    assert c.set_mode(99).result == mav.MAV_RESULT_DENIED
    assert c.command(mav.MAV_CMD_DO_SET_MODE, 0, 15).result == mav.MAV_RESULT_DENIED
    # legacy SET_MODE message: acknowledged with COMMAND_ACK(command=11) like ArduPilot
    c.send(mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15))
    assert c.wait("COMMAND_ACK", lambda m: m.command == 11).result == mav.MAV_RESULT_ACCEPTED
    assert c.arm(False).result == mav.MAV_RESULT_ACCEPTED
    c.wait("HEARTBEAT", lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and m.custom_mode == 15)


def test_every_command_gets_an_ack(sitl):
    s = sitl(DEMO)
    c = s.gcs
    assert c.command(31999).result == mav.MAV_RESULT_UNSUPPORTED  # no such command
    assert c.command(mav.MAV_CMD_NAV_TAKEOFF).result == mav.MAV_RESULT_UNSUPPORTED
    assert c.command_int(mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_INT).result == mav.MAV_RESULT_DENIED
    assert c.command(mav.MAV_CMD_REQUEST_MESSAGE, 99999).result == mav.MAV_RESULT_DENIED
    # NaN and absurd parameters cost an ACK, not the vehicle
    assert c.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, float("nan")).result in (
        mav.MAV_RESULT_DENIED, mav.MAV_RESULT_FAILED)
    assert c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, float("inf"), 1e30).result in (
        mav.MAV_RESULT_DENIED, mav.MAV_RESULT_FAILED)
    assert c.arm().result == mav.MAV_RESULT_ACCEPTED


def test_request_message_autopilot_version_and_home(sitl):
    s = sitl(DEMO)
    c = s.gcs
    assert c.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    av = c.wait("AUTOPILOT_VERSION")
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert c.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    home = c.wait("HOME_POSITION")
    from mission_specs.model.geo import GridFrame
    from mission_specs import load_spec
    spec = load_spec(DEMO)
    assert (home.latitude, home.longitude) == GridFrame.from_spec(spec).cell_to_e7(*spec.world.start)
    gp = c.wait("GLOBAL_POSITION_INT")
    assert (gp.lat, gp.lon) == (home.latitude, home.longitude)  # parked at home


def test_streams_default_rates_and_set_message_interval(sitl):
    s = sitl(DEMO)
    c = s.gcs
    got = c.collect(2.0)
    count = lambda t: sum(m.get_type() == t for m in got)  # noqa: E731
    assert 6 <= count("GLOBAL_POSITION_INT") <= 10  # 4 Hz
    assert 6 <= count("LOCAL_POSITION_NED") <= 10
    assert 1 <= count("SYS_STATUS") <= 3  # 1 Hz
    assert 1 <= count("MISSION_CURRENT") <= 3
    # 20 Hz on this link only; the companion link keeps 4 Hz
    assert c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50_000).result == 0
    got = c.collect(1.0)
    assert count("GLOBAL_POSITION_INT") >= 15
    got = s.companion.collect(1.0)
    assert count("GLOBAL_POSITION_INT") <= 6
    c.command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert c.wait("MESSAGE_INTERVAL").interval_us == 50_000
    # -1 switches a stream off
    assert c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SYS_STATUS, -1).result == 0
    got = c.collect(1.5)
    assert count("SYS_STATUS") == 0 and count("HEARTBEAT") >= 1


def test_non_finite_message_interval_is_denied_and_the_vehicle_keeps_running(sitl):
    s = sitl(DEMO)
    c = s.gcs
    for bad in (float("nan"), float("inf")):
        ack = c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT, bad)
        assert ack.result == mav.MAV_RESULT_DENIED
    got = c.collect(2.5)  # a poisoned deadline would have killed the process: it still streams
    assert sum(m.get_type() == "HEARTBEAT" for m in got) >= 2
    assert sum(m.get_type() == "GLOBAL_POSITION_INT" for m in got) >= 6
    assert s.proc.poll() is None


def test_params_list_read_set(sitl):
    s = sitl(DEMO)
    c = s.gcs
    c.send(mav.MAVLink_param_request_list_message(1, 1))
    first = c.wait("PARAM_VALUE")
    names = {first.param_id}
    while len(names) < first.param_count:
        names.add(c.wait("PARAM_VALUE").param_id)
    assert {"SIM_SPEEDUP", "SIM_FOV_RADIUS", "SIM_BREAK_HITS", "SIM_DUST_SLIP", "WP_RADIUS", "SYSID_THISMAV"} <= names
    # read by index and by name
    c.send(mav.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert c.wait("PARAM_VALUE").param_index == 0
    assert c.param_get("SIM_BREAK_HITS").param_value == 5
    # set: answered with the value in force
    v = c.param_set("SIM_FOV_RADIUS", 4.5)
    assert v.param_value == pytest.approx(4.5)
    assert c.param_get("SIM_FOV_RADIUS").param_value == pytest.approx(4.5)
    v = c.param_set("SIM_BREAK_HITS", 7, mav.MAV_PARAM_TYPE_INT32)
    assert (v.param_value, v.param_type) == (7, mav.MAV_PARAM_TYPE_INT32)
    # refused sets are answered too, with the unchanged value
    assert c.param_set("SIM_DUST_SLIP", 3.0).param_value == pytest.approx(0.5)  # out of range
    assert c.param_set("SYSID_THISMAV", 9).param_value == 1  # read-only
    assert c.param_set("SIM_DUST_SLIP", float("nan")).param_value == pytest.approx(0.5)
    # the other link hears accepted changes (ArduPilot broadcasts PARAM_VALUE on change)
    s.companion.wait("PARAM_VALUE", lambda m: m.param_id == "SIM_FOV_RADIUS")


def test_companion_statustext_is_forwarded_to_the_gcs_and_targeted_acks_routed(sitl):
    s = sitl(DEMO)
    s.companion.send(mav.MAVLink_statustext_message(mav.MAV_SEVERITY_INFO, b"ETGOA A1 conf 0.83", 0, 0))
    m = s.gcs.wait("STATUSTEXT", lambda m: m.text == "ETGOA A1 conf 0.83")
    assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 191)  # forwarded unchanged
    # a COMMAND_LONG from the GCS to the companion (1, 191) goes to the companion link only
    s.gcs.send(mav.MAVLink_command_long_message(1, 191, 31010, 0, 1, 2, 3, 4, 5, 6, 7))
    fwd = s.companion.wait("COMMAND_LONG", lambda m: m.command == 31010)
    assert fwd.get_srcSystem() == 255
    # and the companion's answer, targeted at the GCS, reaches it
    s.companion.send(mav.MAVLink_command_ack_message(31010, 0, 0, 0, 255, 190))
    ack = s.gcs.wait("COMMAND_ACK", lambda m: m.command == 31010)
    assert ack.get_srcComponent() == 191


def test_guided_reposition_drives_there(sitl):
    s = sitl(DEMO, "--speedup", 50)
    c = s.gcs
    from mission_specs.model.geo import GridFrame
    from mission_specs import load_spec
    spec = load_spec(DEMO)
    frame = GridFrame.from_spec(spec)
    sx, sy = spec.world.start
    lat, lon = frame.cell_to_e7(sx + 6, sy)  # a cell that is no goal: the greedy rule
    # outside GUIDED without the change-mode flag: denied; with it: switches to GUIDED
    assert c.command_int(mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_INT, x=lat, y=lon).result == mav.MAV_RESULT_DENIED
    assert c.command_int(mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_INT, p2=1, x=lat, y=lon).result == 0
    c.wait("HEARTBEAT", lambda m: m.custom_mode == 15)
    c.param_set("SIM_ACT_NOISE", 0.0)
    assert c.arm().result == 0
    c.wait("STATUSTEXT", lambda m: m.text.startswith("Reached destination"), timeout=10)
    sensor = c.wait("ETGOA_SENSOR", lambda m: m.flags & mav.ETGOA_SENSOR_FLAGS_REACHED)
    assert abs(sensor.x - (sx + 6)) <= spec.world.reach_radius and sensor.goal == -1


def test_tlog_readable_by_mavlogdump(sitl, tmp_path):
    tlog = tmp_path / "run.tlog"
    s = sitl(DEMO, "--tlog", tlog)
    s.gcs.param_get("SIM_SEED")
    s.gcs.arm()
    s.stop()
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(tlog)],
                         capture_output=True, text=True, timeout=60, env={"MAVLINK20": "1", "PATH": ""})
    if out.returncode != 0 or not out.stdout:  # older pymavlink: the tool is a script, not a module
        import pymavlink.tools.mavlogdump as tool
        out = subprocess.run([sys.executable, tool.__file__, str(tlog)],
                             capture_output=True, text=True, timeout=60, env={"MAVLINK20": "1", "PATH": ""})
    text = out.stdout
    assert "HEARTBEAT" in text and "PARAM_REQUEST_READ" in text and "PARAM_VALUE" in text  # in and out
    assert "COMMAND_LONG" in text and "COMMAND_ACK" in text
    import time as _time
    year = _time.strftime("%Y")
    stamped = [line for line in text.splitlines() if line.strip()]
    assert stamped and all(line.startswith(year) for line in stamped)  # real timestamps, frames aligned


def test_two_instances_side_by_side(sitl):
    a = sitl(DEMO, "--sysid", 1, sysid=1)
    b = sitl(STATIC, "--sysid", 2, sysid=2)
    assert a.gcs.arm().result == 0
    assert b.gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(2, 1)).result == 0
    assert a.gcs.wait("HEARTBEAT").get_srcSystem() == 1
    assert b.gcs.wait("HEARTBEAT").get_srcSystem() == 2
    assert b.gcs.param_get("SYSID_THISMAV", target=(2, 1)).param_value == 2


def test_rtl_home_and_a_new_episode_by_reboot(sitl):
    s = sitl(DEMO, "--speedup", 50)
    c = s.gcs
    from mission_specs.model.geo import GridFrame
    from mission_specs import load_spec
    spec = load_spec(DEMO)
    frame = GridFrame.from_spec(spec)
    sx, sy = spec.world.start
    c.param_set("SIM_ACT_NOISE", 0.0)
    lat, lon = frame.cell_to_e7(sx, sy + 6)
    assert c.command_int(mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_INT, p2=1, x=lat, y=lon).result == 0
    assert c.arm().result == 0
    c.wait("STATUSTEXT", lambda m: m.text == "Reached destination", timeout=10)
    assert c.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == 0
    c.wait("HEARTBEAT", lambda m: m.custom_mode == 11)
    c.wait("STATUSTEXT", lambda m: m.text == "Reached home", timeout=10)
    c.wait("HEARTBEAT", lambda m: m.custom_mode == 4)  # RTL ends in HOLD
    # a new home: here; HOME_POSITION follows
    assert c.command(mav.MAV_CMD_DO_SET_HOME, 1).result == 0
    c.wait("HOME_POSITION")
    # reboot = a new episode with SIM_SEED: step 0, disarmed, at the start cell
    assert c.param_set("SIM_SEED", 5, mav.MAV_PARAM_TYPE_INT32).param_value == 5
    assert c.param_get("SIM_STEP").param_value > 0
    assert c.command(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == 0
    c.wait("STATUSTEXT", lambda m: m.text == "New episode, seed 5")
    sensor = c.wait("ETGOA_SENSOR", lambda m: m.step == 0)
    assert (sensor.x, sensor.y) == (sx, sy) and not sensor.flags & mav.ETGOA_SENSOR_FLAGS_ARMED
    assert c.param_get("SIM_STEP").param_value == 0
