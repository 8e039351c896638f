"""A step's sensor frame (ETGOA_SENSOR + its ETGOA_DETECTIONS) and what a new ETGOA_SENSOR means.

`classify` is the table of docs/architecture.md ("Link health, restarts and resumption"), a
pure function of the frame's step and vehicle clock and of what the companion has handled.
Within one boot `time_boot_ms` only grows and the vehicle republishes only its current step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.hazards import KIND_NAME
from mission_specs import Hazard

ENDED = mav.ETGOA_SENSOR_FLAGS_REACHED | mav.ETGOA_SENSOR_FLAGS_BROKEN  # frames that carry their outcome
OVER = ENDED | mav.ETGOA_SENSOR_FLAGS_EPISODE_OVER  # frames after which the vehicle drives no more
REORDER_MS = 500  # a clock this far behind the newest one seen: a rebooted vehicle
STALE_STEPS = 8  # incomplete frames this far behind the newest are leftovers of lost datagrams


class FrameKind(str, Enum):
    REBOOT = "reboot"  # clock well behind the newest frame seen
    NEXT = "next"  # a later step: decide on it once complete
    REPUBLISH = "republish"  # the step just handled: ack again or finish its work
    NEW_EPISODE = "new_episode"  # an earlier step with a newer clock: a new episode on the same boot
    LATE_DUPLICATE = "late_duplicate"  # an earlier step with an older clock: ignored

    @property
    def restart(self) -> bool:
        """The vehicle claims a new episode (it still has to prove it: see RestartWitness)."""
        return self in (FrameKind.REBOOT, FrameKind.NEW_EPISODE)


def classify(step: int, clock_ms: int, last_step: int, newest_ms: int | None) -> FrameKind:
    """What an ETGOA_SENSOR of `step` at vehicle clock `clock_ms` is, given the last step handled
    (-1 for none) and the newest clock seen on the current boot (None for none)."""
    if newest_ms is not None and clock_ms + REORDER_MS < newest_ms:
        return FrameKind.REBOOT
    if last_step < 0 or step > last_step:
        return FrameKind.NEXT
    if step == last_step:
        return FrameKind.REPUBLISH
    if newest_ms is not None and clock_ms > newest_ms:
        return FrameKind.NEW_EPISODE
    return FrameKind.LATE_DUPLICATE


def hazard(kind: int, x: float, y: float, r: float, max_radius: float = math.inf) -> Hazard | None:
    """One ETGOA_DETECTIONS entry, or None when its numbers cannot be a hazard (not finite,
    r <= 0 or beyond `max_radius`)."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(r) and 0 < r <= max_radius):
        return None
    return Hazard(KIND_NAME.get(int(kind), "crater"), float(x), float(y), float(r))


@dataclass
class Frame:
    """One step's sensor frame being assembled from ETGOA_SENSOR + ETGOA_DETECTIONS."""

    sensor: object = None
    detections: dict = field(default_factory=dict)  # first index -> list of Hazard (None: malformed entry)
    arrived: float = 0.0  # perf_counter when the datagram that completed the frame was read
    needs_detections: bool = True  # False when the hazards come from another sensing source

    def complete(self) -> bool:
        if self.sensor is None:
            return False
        return not self.needs_detections or sum(len(v) for v in self.detections.values()) >= self.sensor.n_detections

    def hazards(self) -> tuple[Hazard, ...]:
        """The step's detections; entries that were malformed (None) count for completeness only."""
        return tuple(h for first in sorted(self.detections) for h in self.detections[first] if h is not None)


class FrameBuffer:
    """Frames being assembled, by step; complete ones come out in step order."""

    def __init__(self):
        self.by_step: dict[int, Frame] = {}

    def sensor(self, m, needs_detections: bool = True) -> None:
        fr = self.by_step.setdefault(m.step, Frame())
        fr.sensor, fr.needs_detections = m, needs_detections

    def detections(self, step: int, first: int, entries: list) -> None:
        self.by_step.setdefault(step, Frame()).detections[first] = entries

    def clear(self) -> None:
        self.by_step.clear()

    def complete(self):
        """Yield complete frames in step order (removed as they go)."""
        for step in sorted(self.by_step):
            fr = self.by_step.get(step)
            if fr is not None and fr.complete():
                del self.by_step[step]
                yield fr

    def prune(self) -> None:
        newest = max(self.by_step, default=0)
        for step in [st for st in self.by_step if st < newest - STALE_STEPS]:
            del self.by_step[step]
