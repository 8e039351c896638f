"""Range rays -> the craters they are evidence for, kept in a map that knows what the rays cannot see.

A rangefinder reports where rays stop, not how many craters there are: craters overlap, hide
each other and the one the rover stands in. So the source keeps a map (it starts as the
a-priori map of the episode, the map the core starts from) and folds each sweep in:

1. **Contradicted**: a believed crater through whose disk a ray passes without stopping
   (the ray enters the disk shrunk by `margin` before it ends, by more than `tol`) is gone.
   Free rays count up to the sensor's max range only. A crater containing the rover is never
   contradicted (the rays start inside it).
2. **Explained**: a hit point within `tol` of a kept crater's rim is that crater.
3. **New craters**: the unexplained hit points are covered greedily by circles of the crater
   radius. Candidate centres: for two hits on neighbouring rays less than 2r apart, the
   intersection of the two radius-r circles around them on the far side from the rover (exact
   for two points on one rim); for a lone hit, r beyond it along its ray. A candidate must
   not contain the rover nor be contradicted by any ray. The candidate whose rim explains
   the most hits (within `tol`; among equals, the smallest residuals) is taken first, until
   every hit is explained (at most MAX_NEW per sweep).

Everything the rays do not reach (behind the first rim, beyond the range, dust) stays as
believed. What the source reports is the map's hazards in view, by the dialect's rule
(distance <= r + FOV), so with a map that is the truth's the reading is the dialect's.
"""
from __future__ import annotations

import numpy as np

from mission_specs.model.hazards import CRATER

MAX_NEW = 64  # new craters from one sweep: a hostile sweep cannot flood the map
MAX_HAZARDS = 20_000


def _entry(px: float, py: float, ux, uy, cx, cy, r):
    """Distance along each ray (rows) to where it enters each disk (columns), 0 for a rim through
    the ray's start; inf when it misses or the disk is behind the start."""
    vx, vy = cx - px, cy - py
    along = ux[:, None] * vx[None, :] + uy[:, None] * vy[None, :]
    miss2 = (vx * vx + vy * vy)[None, :] - along * along
    r2 = (r * r)[None, :]
    half = np.sqrt(np.maximum(r2 - miss2, 0.0))
    return np.where((miss2 < r2) & (along > 0), np.maximum(along - half, 0.0), np.inf)


class ObstacleMap:
    def __init__(self, prior: np.ndarray, crater_r: float, tol: float = 0.3, margin: float = 0.3):
        self.prior = np.asarray(prior, float).reshape(-1, 4).copy()
        self.crater_r = float(crater_r)
        self.tol = tol
        self.margin = margin
        self.reset()

    def reset(self) -> None:
        self.hazards = self.prior.copy()
        self.removed = self.added = 0

    def update(self, x: float, y: float, bearings: np.ndarray, ranges: np.ndarray, reach: np.ndarray) -> None:
        """Fold one set of rays from (x, y) in: bearings (deg from north), ranges (cells, inf = free),
        reach (cells: the sensor's max range for each ray)."""
        if not len(bearings):
            return
        b = np.radians(bearings)
        ux, uy = np.sin(b), np.cos(b)
        stop = np.minimum(ranges, reach)  # how far each ray is known to be free
        h = self.hazards
        crater = h[:, 3].astype(int) == CRATER
        d = np.hypot(h[:, 0] - x, h[:, 1] - y)
        reachable = d - h[:, 2] < stop.max()  # no ray gets near the others: only these can be refuted
        test = np.flatnonzero(crater & (d >= h[:, 2]) & reachable)
        gone = np.zeros(len(h), bool)
        if len(test):
            gone[test] = self._contradicted(x, y, ux, uy, stop, h[test, 0], h[test, 1], h[test, 2])
        if gone.any():
            self.hazards = h = h[~gone]
            self.removed += int(gone.sum())
            crater = crater[~gone]
        hit = np.isfinite(ranges) & (ranges <= reach)
        px, py = x + ranges[hit] * ux[hit], y + ranges[hit] * uy[hit]
        if not len(px):
            return
        kept = h[crater]
        if len(kept):
            rim = np.abs(np.hypot(px[:, None] - kept[None, :, 0], py[:, None] - kept[None, :, 1]) - kept[None, :, 2])
            todo = ~(rim <= self.tol).any(axis=1)
        else:
            todo = np.ones(len(px), bool)
        if todo.any():
            new = self._cover(x, y, ux, uy, stop, px[todo], py[todo], ux[hit][todo], uy[hit][todo], bearings[hit][todo])
            room = MAX_HAZARDS - len(self.hazards)
            if len(new) and room > 0:
                rows = np.column_stack([new[:room], np.full((min(len(new), room), 1), self.crater_r),
                                        np.full((min(len(new), room), 1), CRATER)])
                self.hazards = np.vstack([self.hazards, rows])
                self.added += len(rows)

    def _contradicted(self, x, y, ux, uy, stop, cx, cy, r) -> np.ndarray:
        inner = np.maximum(r - self.margin, 1e-3)
        t = _entry(x, y, ux, uy, cx, cy, inner)
        return (t < stop[:, None] - self.tol).any(axis=0)

    def _cover(self, x, y, ux, uy, stop, px, py, pux, puy, pb) -> np.ndarray:
        """Centres (M, 2) of new craters explaining the hits (px, py) greedily."""
        r = self.crater_r
        cands = [np.column_stack([px + r * pux, py + r * puy])]
        order = np.argsort(pb)
        a, c = order[:-1], order[1:]
        gap = (pb[c] - pb[a]) % 360.0
        near = np.hypot(px[c] - px[a], py[c] - py[a])
        ok = (gap <= 15.0) & (near > 1e-6) & (near < 2 * r)
        a, c, near = a[ok], c[ok], near[ok]
        if len(a):
            mx, my = (px[a] + px[c]) / 2, (py[a] + py[c]) / 2
            off = np.sqrt(np.maximum(r * r - (near / 2) ** 2, 0.0))
            nx, ny = -(py[c] - py[a]) / near, (px[c] - px[a]) / near  # unit normal of the chord
            sign = np.where(nx * (mx - x) + ny * (my - y) >= 0, 1.0, -1.0)  # the side away from the rover
            cands.append(np.column_stack([mx + sign * off * nx, my + sign * off * ny]))
        cand = np.vstack(cands)
        valid = np.hypot(cand[:, 0] - x, cand[:, 1] - y) >= r - self.tol
        if valid.any():
            valid[valid] = ~self._contradicted(x, y, ux, uy, stop, cand[valid, 0], cand[valid, 1],
                                               np.full(int(valid.sum()), r))
        cand = cand[valid]
        if not len(cand):
            return np.empty((0, 2))
        resid = np.abs(np.hypot(px[None, :] - cand[:, None, 0], py[None, :] - cand[:, None, 1]) - r)
        explains = resid <= self.tol
        left = np.ones(len(px), bool)
        out = []
        while left.any() and len(out) < MAX_NEW:
            n = (explains & left[None, :]).sum(axis=1)
            # most hits first; among equals the tightest rim (residuals < tol each, so < 1 in all)
            score = n - 1e-3 * np.where(explains & left[None, :], resid, 0.0).sum(axis=1)
            best = int(np.argmax(score))
            if n[best] == 0:
                break  # hits no valid circle explains (contradicted everywhere): not believed
            out.append(cand[best])
            left &= ~explains[best]
        return np.array(out).reshape(-1, 2)

    def in_view(self, x: float, y: float, fov: float) -> np.ndarray:
        """The map's hazards in view from (x, y): distance <= r + fov (the dialect's rule)."""
        h = self.hazards
        return h[np.hypot(h[:, 0] - x, h[:, 1] - y) <= h[:, 2] + fov]
