"""Standard range messages as rays on the grid: OBSTACLE_DISTANCE (330) and DISTANCE_SENSOR (132).

A `Sweep` is a set of rays from the vehicle: compass bearings (degrees clockwise from north)
and ranges in cells, `inf` where the ray met nothing within the sensor's `max_cells`. The
field meanings are common.xml's:

- OBSTACLE_DISTANCE: `distances[72]` in cm; element i points at angle_offset + i x increment
  (`increment_f` when non-zero, else the integer `increment`; clockwise positive). In
  MAV_FRAME_BODY_FRD the angles are from the vehicle's front, so the heading is added; in
  MAV_FRAME_GLOBAL (0, the default) and MAV_FRAME_LOCAL_NED (1) they are from north; elements
  past one full turn are skipped. UINT16_MAX
  = unknown (the ray is skipped), max_distance + 1 = no obstacle (free to max_distance); values
  below min_distance or above max_distance + 1 are not measurements (skipped). 0 is valid.
- DISTANCE_SENSOR: one ray along `orientation`; only the horizontal ones are used,
  MAV_SENSOR_ROTATION_NONE and YAW_45 ... YAW_315, yaw clockwise from the front as ArduPilot
  and PX4 read it (common.xml's field text calls YAW_90 "left-facing", which contradicts
  both and the yaw sign of body FRD; we follow the autopilots). A reading at or beyond
  max_distance is "nothing in range".

`parse_*` raise ValueError naming what is wrong; the caller drops and counts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from etgoa_msgs.mavlink import etgoa as mav

UINT16_MAX = 65535
NORTH_FRAMES = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_LOCAL_NED)
BODY_FRAMES = (mav.MAV_FRAME_BODY_FRD,)
HORIZONTAL_YAW = {getattr(mav, f"MAV_SENSOR_ROTATION_{n}"): deg for n, deg in
                  (("NONE", 0), ("YAW_45", 45), ("YAW_90", 90), ("YAW_135", 135), ("YAW_180", 180),
                   ("YAW_225", 225), ("YAW_270", 270), ("YAW_315", 315))}


@dataclass(frozen=True)
class Sweep:
    bearings: np.ndarray  # degrees clockwise from north
    ranges: np.ndarray  # cells; inf = nothing within max_cells
    max_cells: float


def _finite(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name} {v!r} is not a finite number")
    return float(v)


def parse_obstacle_distance(m, heading_deg: float | None, cell_size_m: float) -> Sweep:
    """The rays of one OBSTACLE_DISTANCE; `heading_deg` (None: unknown) is needed in body frames."""
    dist = list(m.distances)
    if len(dist) != 72:
        raise ValueError(f"distances has {len(dist)} elements, not 72")
    inc_f = _finite("increment_f", getattr(m, "increment_f", 0.0))
    inc = inc_f if inc_f != 0 else float(m.increment)
    if inc == 0 or abs(inc) > 360:
        raise ValueError(f"increment {inc:g} deg: not in (0, 360] degrees either way")
    offset = _finite("angle_offset", getattr(m, "angle_offset", 0.0))
    lo, hi = int(m.min_distance), int(m.max_distance)
    if hi <= lo or hi >= UINT16_MAX - 1:
        raise ValueError(f"min_distance {lo} / max_distance {hi}: no valid range")
    frame = int(getattr(m, "frame", mav.MAV_FRAME_GLOBAL))
    if frame in BODY_FRAMES:
        if heading_deg is None:
            raise ValueError("body-frame sweep before any heading (ATTITUDE or GLOBAL_POSITION_INT.hdg)")
        base = heading_deg
    elif frame in NORTH_FRAMES:
        base = 0.0
    else:
        raise ValueError(f"frame {frame}: only MAV_FRAME_BODY_FRD, GLOBAL or LOCAL_NED")
    d = np.array(dist, dtype=float)
    free = d == hi + 1
    valid = ((d >= lo) & (d <= hi)) | free
    valid &= np.arange(72) * abs(inc) < 360 - 1e-9  # elements past one full turn would repeat a bearing
    if not valid.any():
        raise ValueError("no element is a measurement (all unknown or out of range)")
    bearings = (base + offset + np.arange(72) * inc) % 360.0
    cells = np.where(free, np.inf, d / 100.0 / cell_size_m)
    return Sweep(bearings[valid], cells[valid], hi / 100.0 / cell_size_m)


def parse_distance_sensor(m, heading_deg: float | None, cell_size_m: float) -> Sweep:
    """The one ray of a DISTANCE_SENSOR; ValueError for a sensor that is not horizontal or not valid."""
    yaw = HORIZONTAL_YAW.get(int(m.orientation))
    if yaw is None:
        raise ValueError(f"orientation {m.orientation}: not a horizontal yaw rotation")
    if heading_deg is None:
        raise ValueError("a reading before any heading (ATTITUDE or GLOBAL_POSITION_INT.hdg)")
    lo, hi, d = int(m.min_distance), int(m.max_distance), int(m.current_distance)
    if hi <= lo:
        raise ValueError(f"min_distance {lo} / max_distance {hi}: no valid range")
    if d < lo:
        raise ValueError(f"current_distance {d} below min_distance {lo}")
    t = math.inf if d >= hi else d / 100.0 / cell_size_m
    return Sweep(np.array([(heading_deg + yaw) % 360.0]), np.array([t]), hi / 100.0 / cell_size_m)


def heading_of(m) -> float | None:
    """The compass heading (degrees) an ATTITUDE or GLOBAL_POSITION_INT carries, None if it has none."""
    t = m.get_type()
    if t == "ATTITUDE":
        yaw = m.yaw
        return math.degrees(yaw) % 360.0 if isinstance(yaw, float) and math.isfinite(yaw) else None
    if t == "GLOBAL_POSITION_INT":
        return None if m.hdg == UINT16_MAX or m.hdg > 35999 else m.hdg / 100.0
    return None
