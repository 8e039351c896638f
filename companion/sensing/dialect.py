"""Sensing from the vehicle's own ETGOA_SENSOR + ETGOA_DETECTIONS frame (this project's SITL).

Exactly what the companion did before sources were pluggable: counts and flags from the
ETGOA_SENSOR, hazards from the frame's ETGOA_DETECTIONS, so the default path is unchanged.
Without a dialect frame (a vehicle with only standard telemetry) it has nothing to say: an
empty reading, warned about once.
"""
from __future__ import annotations

import logging

from companion.sensing import Reading, Sensing
from etgoa_msgs.mavlink import etgoa as mav

log = logging.getLogger("etgoa.companion")
EMPTY = Reading((), 0, 0, False, False)


class DialectSensing(Sensing):
    name = "etgoa"
    frame_detections = True
    observes_frame = True

    def __init__(self):
        self._warned = False

    def read(self, step: int, x: float, y: float, frame=None) -> Reading:
        s = getattr(frame, "sensor", None)
        if s is None or not hasattr(s, "n_detections") or getattr(s, "own", False):
            if not self._warned:
                log.warning("--sensing etgoa: the vehicle sends no ETGOA frames; no detections "
                            "(use --sensing virtual or zenoh)")
                self._warned = True
            return EMPTY
        return Reading(frame.hazards(), s.craters, s.dust, bool(s.flags & mav.ETGOA_SENSOR_FLAGS_IN_DUST),
                       bool(s.flags & mav.ETGOA_SENSOR_FLAGS_CRATER_HIT))
