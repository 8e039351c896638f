"""The companion's side of the vehicle's mission: upload and make current, driving, and the vehicle's mission state.

Thin over `companion.mission_client` (the protocols); here is what they mean for an episode:
our missions are [home, goal], the goal of a mission read back is `GoalTable.resolve` of item 1
(the vehicle's own rule), and a complete mission to a goal is a delivery the vehicle vouches for.
Every call may raise LinkError.
"""
from __future__ import annotations

import logging

from companion import mission_client as mc
from companion.live.episode import Episode
from companion.vehicle_link import LinkError, VehicleLink
from etgoa.mavlink import etgoa as mav
from etgoa.mavlink.modes import RoverMode
from etgoa.model.agent_view import AgentView
from etgoa.model.geo import GridFrame

log = logging.getLogger("etgoa.companion")


class MissionSide:
    def __init__(self, link: VehicleLink, view: AgentView):
        self.link = link
        self.view = view
        self.grid = GridFrame.from_spec(view)
        self.home = self.grid.cell_to_latlon(*view.world.start)

    def send_goal(self, ep: Episode, goal: int) -> None:
        """Make `goal` the vehicle's mission: upload [home, goal], then make item 1 current."""
        g = self.view.goals[goal]
        ep.goal_item_reached = False
        mc.upload(self.link, mc.goal_mission(self.home, self.grid.cell_to_latlon(g.x, g.y)))
        mc.set_current(self.link, 1)
        ep.mission_item = 1

    def ensure_driving(self) -> None:
        if self.link.vehicle.custom_mode != RoverMode.AUTO:
            mc.set_mode(self.link, "AUTO")
        if not self.link.vehicle.armed:
            mc.arm(self.link)

    def goal_of_mission(self, items) -> int | None:
        """The spec goal a mission drives to (item 1 within reach of a goal), if any."""
        if len(items) < 2:
            return None
        x, y = self.grid.latlon_to_cell(items[1].lat, items[1].lon)
        return self.view.goal_table.resolve(x, y)  # the vehicle's own rule (sitl_sim.navigation)

    def vehicle_goal(self) -> int | None:
        """The goal of the mission on the vehicle now (read back)."""
        return self.goal_of_mission(mc.download(self.link))

    def complete(self, ep: Episode) -> bool:
        """Is the vehicle's mission complete? Asked now (MISSION_CURRENT)."""
        m = mc.mission_current(self.link)
        ep.mission_item, ep.mission_state = m.seq, getattr(m, "mission_state", 0)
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
