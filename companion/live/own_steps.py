"""Steps made by the companion from standard telemetry, for a vehicle that publishes no ETGOA frames.

The ET-GOA core thinks in grid steps. This project's SITL says when a step happened
(ETGOA_SENSOR); an ArduPilot, PX4 or MAVSDK vehicle only reports where it is. So from
GLOBAL_POSITION_INT (or LOCAL_POSITION_NED, NED metres from the spec's origin) the companion
makes its own: a step each time the vehicle enters a new grid cell (a jump over k cells counts
k steps: the kernel moves one cell per step), and, while the vehicle is armed and stays in its
cell, a step every `timeout_s` seconds (a stuck vehicle spends its budget too). Every other
position report republishes the current step, which bears out an episode's first frame.

Each step is an `OwnFrame` shaped like an ETGOA_SENSOR (step, x, y, hits, flags, clock), so it
goes through the same intake, plausibility, classification and loop as the dialect's frames.
Its hazards and flags come from the sensing source read at the step's cell; hits are counted
here (a step ending inside a crater is a hit, as in the kernel); REACHED is the one reach rule
against the goal the companion confirmed; BROKEN at the breaking number of hits; EPISODE_OVER
at the spec's last step. The clock is the vehicle's `time_boot_ms`: when it runs back by more
than REORDER_MS the vehicle rebooted, and the steps start again from 0 (a new episode, which
the restart witness still has to see borne out).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from companion.live.frames import REORDER_MS
from companion.sensing import Reading
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.goals import in_reach

F = mav


@dataclass
class OwnFrame:
    """One step made from telemetry; reads like an ETGOA_SENSOR to the loop."""

    step: int
    x: float
    y: float
    hits: int
    flags: int
    time_boot_ms: int
    reading: Reading
    sysid: int = 1
    own: bool = True
    n_detections: int = 0  # complete without ETGOA_DETECTIONS

    craters = property(lambda self: self.reading.craters)
    dust = property(lambda self: self.reading.dust)

    def get_type(self) -> str:
        return "OWN_STEP"

    def get_srcSystem(self) -> int:
        return self.sysid

    def get_srcComponent(self) -> int:
        return mav.MAV_COMP_ID_AUTOPILOT1


class OwnSteps:
    def __init__(self, view, grid, sensing, timeout_s: float, clock):
        self.view = view
        self.grid = grid
        self.sensing = sensing
        self.timeout_s = timeout_s
        self.clock = clock
        self.reset()

    def reset(self) -> None:
        self.frame: OwnFrame | None = None
        self.cell: tuple[int, int] | None = None
        self.hits = 0
        self.since = 0.0  # clock() of the latest step
        self.vehicle_ms: int | None = None

    def cell_of(self, m) -> tuple[int, int] | None:
        """The grid cell of a GLOBAL_POSITION_INT / LOCAL_POSITION_NED, None when not a position."""
        t = m.get_type()
        if t == "GLOBAL_POSITION_INT":
            if m.lat == 0 and m.lon == 0:
                return None  # no fix yet
            fx, fy = self.grid.e7_to_cell(m.lat, m.lon)
        elif t == "LOCAL_POSITION_NED":
            fx, fy = self.grid.ned_to_cell(m.x, m.y)
        else:
            return None
        if not (math.isfinite(fx) and math.isfinite(fy)):
            return None
        return self.grid.clip(round(fx), round(fy))

    def on_position(self, m, goal: int | None, armed: bool, sysid: int) -> OwnFrame | None:
        """The frame this position report makes (a new step or the current one again)."""
        cell = self.cell_of(m)
        if cell is None:
            return None
        ms = int(getattr(m, "time_boot_ms", 0))
        if self.vehicle_ms is not None and ms + REORDER_MS < self.vehicle_ms:
            self.reset()  # the vehicle's clock ran back: it rebooted; its steps start again
        self.vehicle_ms = ms if self.vehicle_ms is None else max(self.vehicle_ms, ms)
        now = self.clock()
        if self.frame is None:
            return self._step(0, cell, ms, goal, armed, sysid, now)
        if cell != self.cell:
            # k cells at once are k steps (one cell per step), so the plausibility rules hold for a
            # jump too; a position glitch costs budget, but never locks the episode out
            gap = abs(cell[0] - self.cell[0]) + abs(cell[1] - self.cell[1])
            return self._step(self.frame.step + gap, cell, ms, goal, armed, sysid, now)
        if armed and now - self.since >= self.timeout_s:
            return self._step(self.frame.step + 1, cell, ms, goal, armed, sysid, now)
        return self.frame  # the same step again

    def _step(self, step: int, cell, ms: int, goal, armed: bool, sysid: int, now: float) -> OwnFrame:
        x, y = cell
        r = self.sensing.read(step, x, y)
        hit = step > 0 and r.crater_hit
        self.hits = min(self.hits + int(hit), self.view.vehicle.breaking_hits)
        flags = (F.ETGOA_SENSOR_FLAGS_IN_DUST if r.in_dust else 0) | (F.ETGOA_SENSOR_FLAGS_CRATER_HIT if hit else 0)
        flags |= F.ETGOA_SENSOR_FLAGS_ARMED if armed else 0
        broken = self.hits >= self.view.vehicle.breaking_hits
        if broken:
            flags |= F.ETGOA_SENSOR_FLAGS_BROKEN
        elif goal is not None and step > 0:
            gx, gy = self.view.goal_table.xy[goal]
            if in_reach(math.hypot(x - gx, y - gy), self.view.goal_table.reach_radius):
                flags |= F.ETGOA_SENSOR_FLAGS_REACHED
        step = min(step, self.view.episode.steps)
        if step >= self.view.episode.steps:
            flags |= F.ETGOA_SENSOR_FLAGS_EPISODE_OVER
        self.frame = OwnFrame(step, float(x), float(y), self.hits, flags, ms, r, sysid)
        self.cell, self.since = cell, now
        return self.frame
