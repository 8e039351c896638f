"""The SITL's 360-degree rangefinder: rays from the rover's cell against the truth's craters.

What a lidar on the rover would measure, for OBSTACLE_DISTANCE (docs/mavlink.md, *Sensing*):
`RAYS` rays `INCREMENT_DEG` apart, ray 0 straight ahead (the rover's heading), clockwise seen
from above, each the distance to the first crater rim it meets, or nothing within `max_cells`.
Only craters are obstacles: a dust zone is terrain a rangefinder does not see. A crater the
rover stands in is not seen either (the rays start inside it; its rim is behind the sensor),
which is also what the companion assumes (companion/sensing/obstacle_map.py).
Pure numpy, no MAVLink: the message is built in services/telemetry.py.
"""
from __future__ import annotations

import numpy as np

from mission_specs.model.hazards import CRATER

RAYS = 72  # OBSTACLE_DISTANCE carries 72 distances
INCREMENT_DEG = 5.0  # 72 x 5 = 360: all around, as the spec's omnidirectional FOV


def body_bearings(n: int = RAYS, increment_deg: float = INCREMENT_DEG) -> np.ndarray:
    """Angle of each ray from the vehicle's front, degrees clockwise."""
    return np.arange(n) * increment_deg


def ranges(hazards: np.ndarray, x: float, y: float, heading_deg: float, max_cells: float,
           n: int = RAYS, increment_deg: float = INCREMENT_DEG) -> np.ndarray:
    """Distance (cells) along each ray to the nearest crater rim, inf when none within max_cells.

    Ray k points at compass bearing heading + k * increment (0 north, 90 east); in grid terms
    (x east, y north) its direction is (sin b, cos b).
    """
    out = np.full(n, np.inf)
    h = np.asarray(hazards, float).reshape(-1, 4)
    h = h[h[:, 3].astype(int) == CRATER]
    if not len(h):
        return out
    vx, vy = h[:, 0] - x, h[:, 1] - y
    r = h[:, 2]
    outside = vx * vx + vy * vy >= r * r  # craters the rover is not inside
    vx, vy, r = vx[outside], vy[outside], r[outside]
    if not len(r):
        return out
    b = np.radians(heading_deg + body_bearings(n, increment_deg))
    ux, uy = np.sin(b)[:, None], np.cos(b)[:, None]  # (n, 1) ray directions
    along = ux * vx + uy * vy  # (n, K) distance along the ray to the point closest to the centre
    miss2 = vx * vx + vy * vy - along * along  # squared distance of the ray from the centre there
    half = np.sqrt(np.maximum(r * r - miss2, 0.0))
    # ahead of the rover (along > 0); a rim through the rover's own cell is met at 0, however the
    # rounding of along - half falls (a crater centre exactly r away is outside it, and touching)
    entry = np.where((miss2 <= r * r) & (along > 0), np.maximum(along - half, 0.0), np.inf)
    near = entry.min(axis=1)
    return np.where(near <= max_cells, near, out)
