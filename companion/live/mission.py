"""The companion's side of the vehicle's mission: upload and make current, driving, and the vehicle's mission state.

Thin over `companion.mission_client` (the protocols); here is what they mean for an episode:
our missions are [home, goal], the goal of a mission read back is `GoalTable.resolve` of item 1
(the vehicle's own rule), and a complete mission to a goal is a delivery the vehicle vouches for.
Every call may raise LinkError.

Any autopilot, not only ArduPilot: the heartbeat's `autopilot` field says how modes are spelled
(ArduPilot: one mode number; any other: PX4's main/sub modes). What a vehicle does not answer is
learnt once and not asked again: a vehicle that ignores DO_SET_MISSION_CURRENT gets the legacy
MISSION_SET_CURRENT; one that sends no MISSION_CURRENT on request is judged complete by the
MISSION_ITEM_REACHED of our goal item. `goal_by="reposition"` drives with MAV_CMD_DO_REPOSITION
in the guided mode instead of a mission; its read-back is the target we last had accepted (the
vehicle's mission then says nothing about the goal).
"""
from __future__ import annotations

import logging

from companion import mission_client as mc
from companion.live.episode_state import Episode
from companion.vehicle_link import LinkError, VehicleLink
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.modes import RoverMode
from mission_specs.model.agent_view import AgentView
from mission_specs.model.geo import GridFrame

log = logging.getLogger("etgoa.companion")
GOAL_BY = ("mission", "reposition")
MODE_NUMBER = {"AUTO": RoverMode.AUTO, "GUIDED": RoverMode.GUIDED}


class MissionSide:
    def __init__(self, link: VehicleLink, view: AgentView, goal_by: str = "mission"):
        if goal_by not in GOAL_BY:
            raise ValueError(f"goal_by {goal_by!r}: one of {', '.join(GOAL_BY)}")
        self.link = link
        self.view = view
        self.goal_by = goal_by
        self.grid = GridFrame.from_spec(view)
        self.home = self.grid.cell_to_latlon(*view.world.start)
        self.autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA  # until its heartbeat says otherwise
        self.autopilot_known = False
        self.legacy_current = False  # learnt: DO_SET_MISSION_CURRENT goes unanswered
        self.no_state = False  # learnt: MISSION_CURRENT is not sent on request
        self.guided_goal: int | None = None  # reposition: the goal of the target last accepted
        self.mode_set = False  # non-ArduPilot: our mode command was accepted since the last goal
        self.armed_it = False  # this companion armed the vehicle (not the operator)
        self.readback = mc.Readback(link)  # the periodic read-back (operator.py), answered through the router

    def note_autopilot(self, autopilot: int) -> None:
        """The autopilot's first heartbeat fixes how its modes are spelled; later ones cannot change
        it (a forged heartbeat must not switch our mode numbers)."""
        if not self.autopilot_known:
            self.autopilot, self.autopilot_known = int(autopilot), True

    @property
    def ardupilot(self) -> bool:
        return self.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA

    def send_goal(self, ep: Episode, goal: int) -> None:
        """Make `goal` the vehicle's mission: upload [home, goal], then make item 1 current."""
        g = self.view.goals[goal]
        ep.goal_sent(goal)
        self.readback.cancel()  # begun before our upload, it would report the mission we replace
        if self.goal_by == "reposition":
            mc.reposition(self.link, *self.grid.cell_to_latlon(g.x, g.y))
            self.guided_goal = goal
            return
        mc.upload(self.link, mc.goal_mission(self.home, self.grid.cell_to_latlon(g.x, g.y)))
        self._set_current(1)
        ep.note_mission_current(1)

    def _set_current(self, seq: int) -> None:
        if not self.legacy_current:
            try:
                return mc.set_current(self.link, seq)
            except LinkError as e:
                if self.ardupilot or not self.link.healthy() or "no answer" not in str(e):
                    raise
                log.warning("%s: using MISSION_SET_CURRENT from now on", e)
                self.legacy_current = True
        if not mc.set_current_legacy(self.link, seq):
            log.info("mission current %d: sent (MISSION_SET_CURRENT), the vehicle does not echo it", seq)

    @property
    def driving_mode(self) -> str:
        return "GUIDED" if self.goal_by == "reposition" else "AUTO"

    def in_driving_mode(self, custom_mode: int | None) -> bool:
        """Does a heartbeat's custom_mode say the vehicle drives as we make it drive?"""
        mode = self.driving_mode
        if self.ardupilot:
            return custom_mode == MODE_NUMBER[mode]
        if mode == "AUTO":
            return mc.px4_mode(custom_mode) == mc.PX4_MODES[mode]
        return mc.px4_mode(custom_mode)[0] == mc.PX4_MODES[mode][0]  # PX4's reposition picks its own sub-mode

    def ensure_driving(self, may_arm: bool = True) -> None:
        """The driving mode, then arming when the operator allows it (else the operator arms)."""
        mode = self.driving_mode
        if self.ardupilot:
            if self.link.vehicle.custom_mode != MODE_NUMBER[mode]:
                mc.set_mode(self.link, mode)
        elif mode == "AUTO" and mc.px4_mode(self.link.vehicle.custom_mode) != mc.PX4_MODES[mode]:
            mc.set_mode_px4(self.link, mode)  # PX4's reposition switches mode itself (CHANGE_MODE)
        if may_arm and not self.link.vehicle.armed:
            mc.arm(self.link)
            self.armed_it = True  # the stop policy's default: who armed it answers for leaving it driving

    def hold(self) -> None:
        """Stop the vehicle where it is (HOLD), as the operator's stop policy asks."""
        if self.ardupilot:
            mc.set_mode(self.link, "HOLD")
        else:
            mc.set_mode_px4(self.link, "HOLD")

    def goal_of_mission(self, items) -> int | None:
        """The spec goal a mission drives to (item 1 within reach of a goal), if any."""
        if len(items) < 2:
            return None
        x, y = self.grid.latlon_to_cell(items[1].lat, items[1].lon)
        return self.view.goal_table.resolve(x, y)  # the vehicle's own rule (sitl_sim.navigation)

    def vehicle_goal(self) -> int | None:
        """The goal of the mission on the vehicle now (read back); reposition: the target last
        accepted, while the vehicle is in its guided mode."""
        if self.goal_by == "reposition":
            guided = self.link.vehicle.custom_mode == RoverMode.GUIDED if self.ardupilot else True
            return self.guided_goal if guided else None
        return self.goal_of_mission(mc.download(self.link))

    def complete(self, ep: Episode) -> bool:
        """Is the vehicle's mission complete? Asked now (MISSION_CURRENT)."""
        if self.no_state or self.goal_by == "reposition":
            return ep.goal_item_reached
        try:
            m = mc.mission_current(self.link)
        except LinkError as e:
            if not self.link.healthy() or self.ardupilot:
                raise
            log.warning("%s: judging the mission by MISSION_ITEM_REACHED from now on", e)
            self.no_state = True
            return ep.goal_item_reached
        ep.note_mission_current(m.seq, getattr(m, "mission_state", 0))
        if ep.mission_state == mav.MISSION_STATE_UNKNOWN:  # a vehicle that does not report it
            return ep.goal_item_reached
        return ep.mission_state == mav.MISSION_STATE_COMPLETE

    def delivered_meanwhile(self, ep: Episode) -> int | None:
        """After missed frames: the goal the vehicle completed its mission to meanwhile, else None.

        Complete means the vehicle reached the mission's last item, our goal (docs/mavlink.md:
        MISSION_ITEM_REACHED, then MISSION_CURRENT COMPLETE, then HOLD); the mission is read back
        so the goal is the one the vehicle drove to.
        """
        if not self.complete(ep):
            return None
        return self.vehicle_goal()

    def read_vehicle(self, ep: Episode) -> tuple[int | None, bool]:
        """A companion meeting a vehicle on its way or done: (the goal of its mission, mission complete)."""
        goal, done = None, False
        try:
            done = self.complete(ep)
        except LinkError as e:
            log.warning("mission state: %s", e)
            done = ep.mission_state == mav.MISSION_STATE_COMPLETE  # the stream's, if one came
        try:
            goal = self.vehicle_goal()
        except LinkError as e:
            log.warning("resume: %s", e)
        return goal, done
