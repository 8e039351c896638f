"""Signing that holds: forged frames change nothing, replays fail across links and restarts, unsigned frames steer nothing."""
import pytest

from mission_specs import load_spec
from tests.support import DEMO
from tests.support.mavlink_attack import Attacker, every_stream, forged, heartbeat, unsigned
from tests.support.sitl import KEY_HEX, goal_e7, mav, run_lockstep, waypoint

pytestmark = pytest.mark.integration
KEY = bytes.fromhex(KEY_HEX)
SPEC = load_spec(DEMO)
SEED = 8


def signed_episode(sitl, attack=None):
    """A signed lockstep episode to goal A1; attack(sitl, step) runs before each ack."""
    s = sitl(DEMO, "--lockstep", "--speedup", 0, "--seed", SEED, "--signing-key", KEY_HEX, key=KEY)
    c = s.companion
    if attack:
        attack(s, -1)
    assert c.upload([waypoint(0, 0, 0), waypoint(1, *goal_e7(SPEC, 0))]).type == 0
    assert c.set_mode(10).result == 0
    assert c.arm().result == 0
    frames = run_lockstep(c, 200, lose_ack=lambda step: bool(attack and attack(s, step)))
    return s, frames, [t for t in c.texts() if not t.startswith("Signing:")]


def test_forged_frames_with_any_identity_and_the_last_timestamp_change_nothing(sitl):
    _, reference, ref_texts = signed_episode(sitl)
    attacker = Attacker()
    sent = []
    ack = mav.MAVLink_etgoa_step_ack_message(1, 1, 0)
    arm = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    # every link id of the companion's, the GCS client's and the vehicle's own identity, at 2^48-1
    storm = every_stream(ack, 1, 191) + every_stream(arm, 255, 190) + every_stream(heartbeat(), 1, 1)

    def attack(s, step):
        if step == -1:  # before the episode: at both links
            attacker.send(storm, s.companion.peer)
            attacker.send(storm, s.gcs.peer)
            sent.append(2 * len(storm))
        elif step % 10 == 0:  # and during it, the ack of this very step from the companion's stream
            attacker.send([forged(mav.MAVLink_etgoa_step_ack_message(1, 1, step), 9, 1, 191)], s.companion.peer)
            sent.append(1)
        return False

    s, attacked, texts = signed_episode(sitl, attack)
    assert attacked == reference and texts == ref_texts  # the same episode, frame by frame
    assert s.companion.param_get("SIM_SIG_REJECT").param_value == sum(sent)
    assert attacker.received() == 0  # no reply address moved to the attacker
    attacker.close()


def test_replay_on_another_link_is_rejected(sitl):
    s = sitl(DEMO, "--signing-key", KEY_HEX, key=KEY)
    comp, gcs = s.companion, s.gcs
    raw = mav.MAVLink_param_set_message(1, 1, b"SIM_BREAK_HITS", 9, mav.MAV_PARAM_TYPE_INT32).pack(comp.mav)
    comp.mav.seq += 1
    comp.send_raw(raw)
    assert comp.wait("PARAM_VALUE", lambda m: m.param_id == "SIM_BREAK_HITS").param_value == 9
    assert comp.param_set("SIM_BREAK_HITS", 5, mav.MAV_PARAM_TYPE_INT32).param_value == 5
    gcs.send_raw(raw)  # the captured frame on the GCS link
    comp.send_raw(raw)  # and again where it came from
    assert comp.param_get("SIM_BREAK_HITS").param_value == 5
    assert comp.param_get("SIM_SIG_REJECT").param_value == 2


def test_replay_after_a_restart_is_rejected(sitl):
    s = sitl(DEMO, "--signing-key", KEY_HEX, key=KEY)
    comp = s.companion
    captured = []
    for msg in (mav.MAVLink_param_set_message(1, 1, b"SIM_BREAK_HITS", 9, mav.MAV_PARAM_TYPE_INT32),
                mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)):
        captured.append(msg.pack(comp.mav))
        comp.mav.seq += 1
        comp.send_raw(captured[-1])
    assert comp.wait("PARAM_VALUE", lambda m: m.param_id == "SIM_BREAK_HITS").param_value == 9
    assert comp.wait("COMMAND_ACK").result == mav.MAV_RESULT_ACCEPTED
    s.stop()

    again = sitl(DEMO, "--signing-key", KEY_HEX, key=KEY, ready=False)
    c2 = again.companion
    c2.wait("HEARTBEAT")  # learn where the new vehicle is, say nothing yet
    for raw in captured:  # the first frames of that stream this run hears: replays
        c2.send_raw(raw)
    c2.heartbeat()
    assert c2.param_get("SIM_BREAK_HITS").param_value == 5
    beats = [m for m in c2.collect(1.2) if m.get_type() == "HEARTBEAT"]
    assert beats and not any(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED for m in beats)
    assert c2.param_get("SIM_SIG_REJECT").param_value == 2


def test_unsigned_heartbeats_do_not_move_the_reply_address(sitl):
    s = sitl(DEMO, "--signing-key", KEY_HEX, key=KEY)
    attacker = Attacker()
    beats = [unsigned(heartbeat(mav.MAV_TYPE_GCS), 1, 191), unsigned(heartbeat(mav.MAV_TYPE_GCS), 255, 190)]
    for _ in range(20):
        attacker.send(beats, s.companion.peer)
        attacker.send(beats, s.gcs.peer)
    # two heartbeat periods and a margin: a window of one 1 Hz period (1.0 s, as before) holds no
    # heartbeat whenever the next one is a few ms late, however well the vehicle is doing
    got = s.companion.collect(2.2)
    assert [m for m in got if m.get_type() == "HEARTBEAT"]  # the onboard stream still comes to its client
    assert attacker.received() == 0
    assert s.companion.param_get("SIM_SIG_REJECT").param_value == 80
    # an unsigned RADIO_STATUS is taken (radios cannot sign) but steers nothing either
    attacker.send([unsigned(mav.MAVLink_radio_status_message(200, 200, 50, 10, 10, 0, 0), 1, 68)], s.companion.peer)
    s.companion.collect(0.5)
    assert attacker.received() == 0
    assert s.companion.param_get("SIM_SIG_REJECT").param_value == 80  # taken, not rejected
    attacker.close()
