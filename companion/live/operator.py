"""The operator's side of the vehicle: noticing their hand, standing down, resuming, their acknowledgement.

`Authority` (authority.py) is the rule; this carries it out against the link: it reads the
vehicle's latest heartbeat, reads the mission back now and then to notice one uploaded by
someone else, says every stand-down and resume over STATUSTEXT (NOTICE) and the feed, answers
MAV_CMD_USER_1 with COMMAND_ACK, and makes the vehicle drive again when the operator says so.
"""
from __future__ import annotations

import logging

from companion.live.authority import ACCEPT_COMMAND, COMMAND, Authority, VehicleView
from companion.live.episode_state import Episode
from companion.vehicle_link import LinkError
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.modes import RoverMode

log = logging.getLogger("etgoa.companion")
MISSION_CHECK_S = 5.0  # how often a mission we drive is read back to notice one uploaded by someone else


def mode_name(custom_mode) -> str:
    try:
        return RoverMode(custom_mode).name
    except ValueError:
        return str(custom_mode)


class Operator:
    def __init__(self, authority: Authority, link, mission, reports, names):
        self.authority = authority
        self.link = link
        self.mission = mission
        self.reports = reports
        self.names = names
        self.next_mission_check = 0.0

    def vehicle(self) -> VehicleView:
        v = self.link.vehicle
        return VehicleView(v.last_heartbeat, v.armed, self.mission.in_driving_mode(v.custom_mode),
                           mode_name(v.custom_mode))

    def heed(self, ep: Episode, step: int, ends: bool) -> None:
        """Before a step's work: has the operator taken the vehicle, or given it back? `ends`: the frame
        ends the episode, when the vehicle holds by itself (so it proves nothing)."""
        auth = self.authority
        if ep.core is None or ep.outcome is not None:
            return
        v = self.vehicle()
        if auth.standing_down is not None:
            if auth.operator_resumed(v):
                self._say_resumed(step, "mode", v.mode)
            return
        if ends or ep.mission_state == mav.MISSION_STATE_COMPLETE or ep.delivered_goal is not None \
                or self.link.vehicle.critical:
            return
        reason = auth.check(v) or self._mission_replaced(ep)
        if reason is not None:
            self._said_standing_down(step, reason)

    def _said_standing_down(self, step: int, reason: str) -> None:
        self.reports.text(mav.MAV_SEVERITY_NOTICE, f"ETGOA standing down: {reason}")
        self.reports.event("stand_down", step, reason=reason, authority=self.authority.kind)
        log.warning("standing down at step %d: %s (assessing and reporting only)", step, reason)

    def still_ours(self, ep: Episode, step: int) -> bool:
        """Right before we replace our mission with another goal's: is the one on the vehicle still ours?

        The periodic read-back leaves up to MISSION_CHECK_S in which a mission the operator uploaded
        would be overwritten by our next re-target, the very thing yielding must not do; one read here
        (a few ms, on a step that assessed anyway) closes that window but for the read's own length.
        A read that fails says nothing either way: we re-target, and the periodic check stays. A retried
        re-target reads back our own new mission when the vehicle took the upload but its ack or the
        make-current's went missing (CI at 30 % loss stood down so): that one is ours too."""
        if self.authority.engaged_at is None or self.mission.goal_by != "mission" or ep.goal is None:
            return True
        self.mission.readback.cancel()
        try:
            goal = self.mission.vehicle_goal()
        except LinkError as e:
            log.warning("mission read-back before re-targeting: %s", e)
            return True
        if ep.ours(goal):
            return True
        self._said_standing_down(step, self.authority.stand_down("mission replaced by the operator",
                                                                 self.link.clock()))
        return False

    def _mission_replaced(self, ep: Episode) -> str | None:
        """Read our mission back every MISSION_CHECK_S while we drive it: one driving elsewhere is
        someone else's (the companion uploads only to ep.goal and confirms it, or to a goal whose upload
        or make-current went unanswered, which the vehicle may have taken all the same: ep.ours).

        The read-back does not hold up the step: it is started here, its answers come through the
        router between frames (mission_client.Readback), and the first frame after it is complete
        judges it, before that frame's work (a read that crossed our own upload is voided by it).
        Blocking, it had taken a median 3.8 ms of the step it ran in; now the stand-down comes one
        frame after the read-back's start at the earliest, in a check made every MISSION_CHECK_S."""
        auth = self.authority
        now = self.link.clock()
        rb = self.mission.readback
        if auth.engaged_at is None or self.mission.goal_by != "mission" or ep.goal is None:
            rb.cancel()
            return None
        if rb.error is not None:
            log.warning("mission read-back: %s", rb.error)
            rb.error = None
        if rb.items is not None:
            goal = self.mission.goal_of_mission(rb.items)
            rb.cancel()
            if not ep.ours(goal):
                return auth.stand_down("mission replaced by the operator", now)
        # not before MISSION_CHECK_S of driving either: the mission was just uploaded and acknowledged
        if not rb.active and now >= max(self.next_mission_check, auth.engaged_at + MISSION_CHECK_S):
            self.next_mission_check = now + MISSION_CHECK_S
            rb.start(now)
        return None

    def _say_resumed(self, step: int, by: str, how: str) -> None:
        text = f"ETGOA resumed: operator set {how}" if by == "mode" else "ETGOA resumed: operator's acknowledgement"
        self.reports.text(mav.MAV_SEVERITY_NOTICE, text)
        self.reports.event("resumed", step, by=by, authority=self.authority.kind)
        log.info("resumed at step %d (%s)", step, by)

    def on_command(self, ep: Episode, m) -> int:
        """A COMMAND_LONG to the companion's own component: the MAV_RESULT to answer (every command
        gets a COMMAND_ACK; ours is only MAV_CMD_USER_1)."""
        if m.command != ACCEPT_COMMAND:
            return mav.MAV_RESULT_UNSUPPORTED
        auth = self.authority
        if ep.core is None or ep.outcome is not None:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        was_standing_down = auth.standing_down is not None
        result = auth.accept(m.param1, ep.core.goal, len(self.names))
        log.info("MAV_CMD_USER_1 param1=%s from %d/%d: MAV_RESULT %d", m.param1, m.get_srcSystem(),
                 m.get_srcComponent(), result)
        if result == mav.MAV_RESULT_ACCEPTED:
            if was_standing_down:
                self._say_resumed(ep.last_step, "acknowledgement", "")
            else:
                self.reports.event("accepted", ep.last_step, goal=self.names[auth.accepted])
        return result

    def ack(self, m, result: int) -> None:
        self.link.send(mav.MAVLink_command_ack_message(m.command, result, 0, 0, m.get_srcSystem(),
                                                       m.get_srcComponent()))

    def take_over(self, ep: Episode, send_goal) -> None:
        """The operator said yes: the accepted goal (propose) or the core's choice (a resume) becomes the
        vehicle's mission, then the driving mode and, when allowed, arming. Raises LinkError (the
        operator's yes stays, so the next step tries again)."""
        auth = self.authority
        goal = auth.accepted if auth.accepted is not None else ep.core.goal
        previous = ep.goal
        if self.mission.vehicle_goal() != goal:
            send_goal(ep, goal)
        ep.confirm_goal(goal)
        auth.sent(goal)
        self.drive()
        self.reports.text(mav.MAV_SEVERITY_NOTICE, f"ETGOA driving to {self.names[goal]}")
        if previous is not None and previous != goal:
            self.reports.event("goal_changed", ep.last_step, **{"from": self.names[previous], "to": self.names[goal]})

    def drive(self) -> None:
        """Driving mode and arming (if allowed); from now on a mode or arming we did not set is the operator's."""
        self.mission.ensure_driving(self.authority.may_arm)
        self.authority.engaged(self.link.clock())

    @property
    def commands(self) -> bool:
        return self.authority.kind == COMMAND
