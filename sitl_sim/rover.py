"""The rover as its autopilot sees it: the world stepped toward a target, reported back as
the move it made, the position its sensors measure, and the events a GCS is told about.

Nothing here knows modes or missions; the autopilot decides the target and what a reach
means.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect

HEADING_DEG = {(1, 0): 90.0, (-1, 0): 270.0, (0, 1): 0.0, (0, -1): 180.0}
MAX_SPEED_M_S = 300.0  # what the int16 cm/s telemetry fields can carry at high speedups


class Rover:
    def __init__(self, world, frame, params):
        self.world = world
        self.frame = frame
        self.params = params

    def reset(self, seed: int) -> None:
        self.seed = seed
        self.obs = self.world.reset(seed)
        self.goal = -1  # goal index whose policy drove the last step, -1 none
        self.move = (0, 0)
        self.heading = 0.0
        self.step_dt = 0.0
        self.last_step_wall = None
        self.mx, self.my = self.world.measured

    def step(self, target, now: float) -> list[tuple[int, str]]:
        """One grid step toward `target` (None holds); the step's events as (severity, text), in order."""
        was_in_dust = self.obs.in_dust
        self.goal = target if isinstance(target, int) else -1
        x0, y0 = self.obs.x, self.obs.y
        self.obs = obs = self.world.step(target)
        if obs.reached:
            # The world ends an episode at the first reach (the paper's delivery); a mission
            # goes on to its next item, so the rover clears the flag and keeps stepping.
            self.world.continue_after_reach()
        self.move = (obs.x - x0, obs.y - y0)
        if self.last_step_wall is not None:
            self.step_dt = now - self.last_step_wall
        self.last_step_wall = now
        self.mx, self.my = self.world.measured  # the reported position, dust-degraded by the world
        return self._events(was_in_dust)

    def _events(self, was_in_dust: bool) -> list[tuple[int, str]]:
        obs, spec = self.obs, self.world.spec
        out = []
        if self.world.fired:
            out.append((dialect.MAV_SEVERITY_NOTICE,
                        f"Map event at step {obs.step}: {', '.join(e.action for e in self.world.fired)}"))
        if obs.crater_hit:
            out.append((dialect.MAV_SEVERITY_WARNING, f"Crater hit {obs.hits}/{spec.truth_vehicle.breaking_hits}"))
        if obs.in_dust and not was_in_dust:
            out.append((dialect.MAV_SEVERITY_NOTICE, "Entered dust"))
        elif was_in_dust and not obs.in_dust:
            out.append((dialect.MAV_SEVERITY_INFO, "Left dust"))
        if obs.broken:
            out.append((dialect.MAV_SEVERITY_CRITICAL, f"Vehicle broken: {obs.hits} crater hits"))
        return out

    # -- motion as telemetry reports it
    def speed_m_s(self) -> float:
        """Wall-clock speed of the last move."""
        if self.step_dt > 0 and self.move != (0, 0):
            return min(self.frame.cell_size_m / self.step_dt, MAX_SPEED_M_S)
        return 0.0

    def facing(self) -> float:
        """Compass heading of the last move; a held rover keeps facing where it last went."""
        self.heading = HEADING_DEG.get(self.move, self.heading)
        return self.heading
