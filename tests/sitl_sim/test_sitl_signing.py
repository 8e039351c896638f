"""MAVLink 2 signing: unsigned or badly signed writes are rejected and counted, telemetry still flows."""
import pytest

from mission_specs import load_spec
from tests.support import DEMO
from tests.support.sitl import KEY_HEX, Client, goal_e7, mav, waypoint

pytestmark = pytest.mark.integration
KEY = bytes.fromhex(KEY_HEX)


def test_unsigned_and_badly_signed_writes_are_rejected(sitl):
    # the GCS client has no key; the companion client signs with the right one
    s = sitl(DEMO, "--signing-key", KEY_HEX, key=None, companion_key=KEY)
    gcs, comp = s.gcs, s.companion
    gcs.wait("HEARTBEAT")  # telemetry reaches the unsigned client (it parses signed frames unverified)...
    gcs.wait("GLOBAL_POSITION_INT")
    # ...but nothing unsigned is taken, as in ArduPilot (only RADIO_STATUS): not even reads
    gcs.flush()
    gcs.send(mav.MAVLink_param_request_read_message(1, 1, b"SIM_BREAK_HITS", -1))
    gcs.send(mav.MAVLink_mission_request_list_message(1, 1, 0))
    # nor writes: command, param set, mission upload, lockstep ack -> no answer at all
    gcs.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    gcs.send(mav.MAVLink_param_set_message(1, 1, b"SIM_BREAK_HITS", 9, mav.MAV_PARAM_TYPE_INT32))
    gcs.send(mav.MAVLink_mission_count_message(1, 1, 2, 0))
    gcs.send(mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15))
    quiet = gcs.collect(0.8)
    assert not [m for m in quiet if m.get_type() in ("COMMAND_ACK", "MISSION_REQUEST_INT", "MISSION_ACK",
                                                     "MISSION_COUNT")]
    assert not [m for m in quiet if m.get_type() == "PARAM_VALUE" and m.param_id == "SIM_BREAK_HITS"]
    assert all(not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED for m in quiet if m.get_type() == "HEARTBEAT")
    # a client with a wrong key is rejected the same way (its own system id: signing streams are per sender)
    wrong = Client(sysid=250, compid=190, key=bytes(32))
    wrong.peer = gcs.peer
    wrong.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    wrong.send(mav.MAVLink_param_set_message(1, 1, b"SIM_FOV_RADIUS", 1, mav.MAV_PARAM_TYPE_REAL32))
    # the signed companion is obeyed, and sees the rejections counted
    assert comp.arm().result == mav.MAV_RESULT_ACCEPTED
    assert comp.param_get("SIM_BREAK_HITS").param_value == 5
    assert comp.param_get("SIM_FOV_RADIUS").param_value == 10
    comp.wait("STATUSTEXT", lambda m: m.text.startswith("Signing: rejected"))
    rejected = comp.param_get("SIM_SIG_REJECT").param_value
    assert rejected >= 8
    # every frame the vehicle sends is signed (the companion's parser verified it)
    sensor = comp.wait("ETGOA_SENSOR")
    assert sensor.get_signed()
    spec = load_spec(DEMO)
    assert comp.upload([waypoint(0, 0, 0), waypoint(1, *goal_e7(spec, 0))]).type == mav.MAV_MISSION_ACCEPTED
    wrong.close()


def test_bad_key_on_the_command_line_is_refused(tmp_path):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "sitl_sim", str(DEMO), "--signing-key", "abc"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "64 hex digits" in out.stderr
