"""companion.live.authority: what each authority may do, when the companion yields, and the operator's word."""
import math

import pytest

from companion.live.authority import ADVISE, COMMAND, PROPOSE, Authority, VehicleView
from etgoa_msgs.mavlink import etgoa as mav


def beat(t, armed=True, driving=True, mode="AUTO"):
    return VehicleView(heard=t, armed=armed, driving=driving, mode=mode)


def test_command_sends_and_drives_advise_never_propose_only_what_was_accepted():
    assert Authority(COMMAND).may_send(2) and Authority(COMMAND).may_drive()
    advise = Authority(ADVISE)
    assert not advise.may_send(2) and not advise.may_drive() and advise.wants_advice(2)
    advise.advise(2)
    assert not advise.wants_advice(2) and advise.wants_advice(1)
    propose = Authority(PROPOSE)
    assert not propose.may_send(2) and not propose.may_drive() and propose.wants_proposal(2)
    propose.propose(2)
    assert not propose.wants_proposal(2)
    assert propose.accept(0, chosen=2, goals=3) == mav.MAV_RESULT_ACCEPTED and propose.takeover_due
    assert propose.may_send(2) and not propose.may_send(1)
    propose.sent(2)
    propose.engaged(10.0)
    assert not propose.takeover_due and propose.may_drive()


def test_the_acknowledgement_names_the_goal_proposed_or_nothing():
    a = Authority(PROPOSE)
    assert a.accept(0, chosen=1, goals=3) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # nothing proposed yet
    a.propose(1)
    for bad in (1, 3, 4, -1, 0.5, math.nan):  # another goal, off the list, not a goal number
        assert a.accept(bad, chosen=1, goals=3) == mav.MAV_RESULT_DENIED, bad
    assert a.accepted is None
    assert a.accept(2, chosen=1, goals=3) == mav.MAV_RESULT_ACCEPTED and a.accepted == 1  # goal number 2 = index 1
    assert Authority(ADVISE).accept(0, chosen=1, goals=3) == mav.MAV_RESULT_DENIED


def test_heartbeats_before_our_commands_were_acknowledged_prove_nothing():
    a = Authority(COMMAND)
    assert a.check(beat(1.0, armed=False, driving=False, mode="HOLD")) is None  # never engaged
    a.engaged(5.0)
    assert a.check(beat(4.9, armed=False, driving=False, mode="HOLD")) is None  # heard before
    assert a.check(beat(5.5, armed=False, driving=False, mode="HOLD")) is None  # not yet seen driving
    assert a.standing_down is None


@pytest.mark.parametrize("after, reason", [(beat(7.0, mode="HOLD", driving=False), "mode HOLD"),
                                           (beat(7.0, mode="RTL", driving=False), "mode RTL"),
                                           (beat(7.0, armed=False), "disarmed")])
def test_a_mode_or_disarm_not_ours_stands_it_down_until_the_operator_gives_it_back(after, reason):
    a = Authority(COMMAND)
    a.engaged(5.0)
    assert a.check(beat(6.0)) is None
    assert reason in a.check(after)
    assert not a.may_send(1) and not a.may_drive()
    assert a.check(beat(8.0)) is None  # standing down already: said once
    assert not a.operator_resumed(beat(6.5))  # heard before the stand-down
    assert not a.operator_resumed(VehicleView(8.0, after.armed, after.driving, after.mode))
    assert a.operator_resumed(beat(9.0))  # back in AUTO, armed: the operator's word
    assert a.standing_down is None and a.takeover_due  # command: make it drive our goal again


def test_a_replaced_mission_resumes_only_on_a_mode_round_trip_or_the_acknowledgement():
    a = Authority(COMMAND)
    a.engaged(5.0)
    a.check(beat(6.0))
    a.stand_down("mission replaced by the operator", 7.0)
    assert not a.operator_resumed(beat(8.0))  # still AUTO, armed, as when it yielded
    assert a.accept(3, chosen=1, goals=3) == mav.MAV_RESULT_DENIED  # not the goal it would drive
    assert a.accept(2, chosen=1, goals=3) == mav.MAV_RESULT_ACCEPTED
    assert a.standing_down is None and a.takeover_due and a.accepted is None
    a.engaged(9.0)
    assert not a.takeover_due


def test_propose_after_a_resume_by_mode_drives_what_is_on_the_vehicle_and_proposes_again():
    a = Authority(PROPOSE)
    a.propose(0)
    a.accept(0, chosen=0, goals=3)
    a.sent(0)
    a.engaged(5.0)
    a.check(beat(6.0))
    assert a.check(beat(7.0, driving=False, mode="MANUAL"))
    assert a.proposed is None
    a.operator_resumed(beat(8.0, driving=False, mode="MANUAL"))
    assert a.operator_resumed(beat(9.0)) and not a.takeover_due and a.may_drive() and a.wants_proposal(1)


def test_a_restart_proven_by_the_vehicle_starts_afresh():
    a = Authority(COMMAND)
    a.engaged(5.0)
    a.check(beat(6.0))
    a.check(beat(7.0, armed=False, driving=False, mode="HOLD"))  # a reboot looks like this
    a.new_episode()
    assert a.standing_down is None and a.may_send(0) and a.engaged_at is None


def test_unknown_authority_is_refused():
    with pytest.raises(ValueError, match="advise, propose, command"):
        Authority("takeover")


def test_a_mission_read_back_is_ours_if_we_confirmed_it_or_sent_it_since():
    from companion.live.episode_state import Episode

    ep = Episode()
    ep.confirm_goal(0)
    assert ep.ours(0) and not ep.ours(1) and not ep.ours(None)
    ep.goal_sent(1)  # accepted by the vehicle perhaps, its ack lost
    ep.goal_sent(2)  # the next re-target, lost before the vehicle took it
    assert ep.ours(0) and ep.ours(1) and ep.ours(2)  # the vehicle may hold any of them
    ep.confirm_goal(2)
    assert ep.ours(2) and not ep.ours(1) and not ep.ours(0)  # from here only the confirmed one is ours
