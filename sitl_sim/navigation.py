"""The target rule: what a target cell means to the world, and when the rover is there.

A cell within reach_radius of a spec goal is driven to with that goal's Q-policy (the world
target is the goal's index), so a waypoint placed on a goal is flown as the paper's
delivery; the nearest such goal wins. Any other cell is a world target of its own, driven
to by the world's greedy rule. reach_radius is read from the world's spec at every call
because WP_RADIUS changes it while the vehicle runs.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect
from mission_specs.model.goals import GoalTable
from sitl_sim.services.mission import MissionItem


class Navigator:
    def __init__(self, spec, world, frame):
        self.goals = spec.goals  # the loaded spec's: a parameter change never moves a goal
        self.world = world
        self.frame = frame

    def resolve(self, cell: tuple[int, int]):
        """World target for a cell: the nearest spec goal within reach_radius, else the cell itself."""
        g = GoalTable.of(self.goals, self.world.spec.world.reach_radius).resolve(*cell)
        return cell if g is None else g

    def within_reach(self, target, x: int, y: int) -> bool:
        return self.world.within_reach(target, x, y)

    def item_cell(self, item: MissionItem, home: tuple[int, int]) -> tuple[int, int]:
        if item.command == dialect.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return home
        if item.frame == dialect.MAV_FRAME_LOCAL_NED:
            fx, fy = self.frame.ned_to_cell(item.x / 1e4, item.y / 1e4)
            return self.frame.clip(round(fx), round(fy))
        return self.frame.clip(*map(round, self.frame.e7_to_cell(item.x, item.y)))

    def reached_text(self, target, label: str) -> str:
        if isinstance(target, int):
            return f"Reached goal {self.goals[target].name} ({label})"
        return f"Reached {label}"
