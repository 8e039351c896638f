"""What the vehicle's sensors report after a step: the one input type of the ET-GOA core."""
from __future__ import annotations

from dataclasses import dataclass

from mission_specs import Hazard


@dataclass(frozen=True)
class Observation:
    """What the vehicle's sensors report after a step (the paper's s = (x, y, s_c, s_z) + more)."""

    step: int
    x: int
    y: int
    craters: int  # craters in FOV
    dust: int  # dust zones in FOV
    hits: int  # crater hits so far
    in_dust: bool
    crater_hit: bool  # this step entered a crater
    detections: tuple[Hazard, ...] = ()
    reached: bool = False  # within reach of the current target goal
    broken: bool = False
