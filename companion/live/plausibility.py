"""What a frame may claim: documented ranges, and consistency with the episode so far.

No single frame decides (docs/architecture.md, "What an unsigned link trusts"). Every check is a
pure function of the view, the frame and the history the companion holds, and returns the
reason a frame is not believed (None when it is). Ranges are the dialect's documented ones:
positions on the grid (in dust the measured position is noisy, hence the margin), a step
within the episode, hits below the breaking number plus one, hazard counts that one field of
view can hold (`counts_implausible`); history: a vehicle moves at most
one cell per step (kernel.step_cells), hits grow by at most one per step and never shrink,
and a lockstep vehicle waits for our ack, so its steps advance by exactly one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.agent_view import AgentView

F = mav
NOISE_SIGMAS = 5.0  # a measured position in dust lies within this many sigmas of the true cell
# Per step. The shipped specs' busiest field of view holds 62 hazards (experiment1_dynamic); four
# times that leaves room for denser specs while a forged 65,535 or 1,024 cannot buy seconds of
# belief updates per step; 256 is also 16 ETGOA_DETECTIONS messages.
MAX_DETECTIONS = 256
MAX_MOVE_CELLS = 1.0  # one action moves one cell (kernel.step_cells)


@dataclass(frozen=True)
class Limits:
    """The documented ranges of one mission, from the agent's view."""

    width: int
    height: int
    margin: float  # cells: the dust noise allowance around the grid and the goals
    max_step: int
    breaking_hits: int
    max_radius: float  # a hazard's radius: never beyond the grid's diagonal

    @classmethod
    def of(cls, view: AgentView) -> Limits:
        w = view.world
        sigma = view.vehicle.dust_position_noise_m / w.cell_size_m
        return cls(w.width, w.height, NOISE_SIGMAS * sigma + 1e-6, view.episode.steps, view.vehicle.breaking_hits,
                   math.hypot(w.width, w.height))


@dataclass(frozen=True)
class History:
    """What the companion believes of the episode so far (from frames it accepted)."""

    last_step: int = -1
    x: float | None = None
    y: float | None = None
    hits: int = 0
    lockstep: bool = False


def out_of_range(s, lim: Limits) -> str | None:
    """An ETGOA_SENSOR whose numbers no vehicle on this mission can report."""
    if not (math.isfinite(s.x) and math.isfinite(s.y)):
        return "non-finite position"
    m = lim.margin + 0.5
    if not (-m <= s.x <= lim.width - 1 + m and -m <= s.y <= lim.height - 1 + m):
        return f"position ({s.x:.4g}, {s.y:.4g}) off the grid"
    if not 0 <= s.step <= lim.max_step:
        return f"step {s.step} outside 0..{lim.max_step}"
    if not 0 <= s.hits <= lim.breaking_hits:
        return f"hits {s.hits} outside 0..{lim.breaking_hits}"
    return None


def counts_implausible(s) -> str | None:
    """Counts no sensor can report: more hazards than one field of view holds, or, in an
    ETGOA_SENSOR, craters + dust other than n_detections (both count the hazards whose centre
    lies within radius + FOV radius, docs/mavlink.md). An own step's counts come from the
    companion's sensing, so only the cap applies there."""
    if s.craters + s.dust > MAX_DETECTIONS:
        return f"{s.craters} craters + {s.dust} dust zones in view > {MAX_DETECTIONS}"
    if getattr(s, "own", False):
        return None
    if s.n_detections > MAX_DETECTIONS:
        return f"{s.n_detections} detections > {MAX_DETECTIONS}"
    if s.craters + s.dust != s.n_detections:
        return f"{s.craters} craters + {s.dust} dust zones but {s.n_detections} detections"
    return None


def detections_disagree(s, hazards) -> str | None:
    """A complete frame whose detections say other than its counts: as many crater entries as
    `craters`. `hazards` holds only the well-formed entries, so a short list proves nothing."""
    if getattr(s, "own", False) or len(hazards) != s.n_detections:
        return None
    n = sum(h.kind == "crater" for h in hazards)
    return None if n == s.craters else f"{n} crater detections but craters = {s.craters}"


def inconsistent(s, h: History, lim: Limits) -> str | None:
    """A next-step frame that contradicts the episode so far (None for an episode's first frame)."""
    if h.last_step < 0:
        return None
    gap = s.step - h.last_step
    if h.lockstep and s.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP and gap != 1:
        return f"step {s.step} after {h.last_step}: a lockstep vehicle advances by one"
    if not h.hits <= s.hits <= h.hits + gap:
        return f"hits {s.hits} after {h.hits} in {gap} step(s)"
    if h.x is not None and math.hypot(s.x - h.x, s.y - h.y) > gap * MAX_MOVE_CELLS + 2 * lim.margin + 1e-6:
        return f"moved {math.hypot(s.x - h.x, s.y - h.y):.3g} cells in {gap} step(s)"
    return None


def reach_plausible(s, goal: int | None, view: AgentView, lim: Limits) -> bool:
    """REACHED is believable from the frame and history: its position is within reach of the
    goal the vehicle drives to (the one reach rule, GoalTable), noise margin included."""
    if goal is None:
        return False
    gx, gy = view.goal_table.xy[goal]
    return bool(math.hypot(s.x - gx, s.y - gy) <= view.goal_table.reach_radius + lim.margin)


def break_plausible(s, h: History, lim: Limits, vehicle_critical: bool = False) -> bool:
    """BROKEN is believable when the hits reach the breaking number, grown consistently from the
    hits seen before (checked by `inconsistent`) and by a crater hit in this step. With nothing
    seen of the episode yet, two equal frames could both be forged (found by the hostile-link
    test: a forged BROKEN pair ended an episode at its start), so the vehicle's own heartbeat must
    also say so (system status CRITICAL or EMERGENCY)."""
    if s.hits < lim.breaking_hits:
        return False
    if h.last_step < 0:
        return vehicle_critical
    return bool(s.flags & F.ETGOA_SENSOR_FLAGS_CRATER_HIT)



def bears_out(s, first, lim: Limits) -> bool:
    """Does frame `s` bear out `first`, the frame an episode would start from? The vehicle
    republishes it unchanged (lockstep, or idle), or moves on consistently from it (real time)."""
    if s.step == first.step:
        return (s.x, s.y, s.hits, s.flags) == (first.x, first.y, first.hits, first.flags)
    if s.step < first.step or s.time_boot_ms <= first.time_boot_ms:
        return False
    return inconsistent(s, History(first.step, first.x, first.y, first.hits, lockstep=False), lim) is None
