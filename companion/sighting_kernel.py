"""The compiled path's per-step fold of a step's detections into the map belief: the view and the matching.

`MapBelief.update` marks the cells newly in view, finds the a-priori and the seen hazards in view, and takes
for each of them an equal detection (same centre, radius and kind on the 1/1000 grid `hazard_keys` keys on),
one to one, the lowest free index first, a-priori rows before seen rows, each in row order. In Python that
was a dozen small numpy calls and a dictionary of keys built per step for ~10 detections: 100-160 us a step,
more than the truth world's step. `fold` does the same comparisons of the same doubles in one call (hypot
from the same libm, x - hx and r + fov as numpy rounds them, the keys by rint as `np.round` makes them), so
its answers are the Python path's (tests/companion/test_sighting_kernel.py holds them equal over walks through
changing worlds and at the view's exact edge); what the answers change in the belief stays in `MapBelief.update`.
"""
from __future__ import annotations

import math

import numpy as np

from companion.rollout_kernel import AVAILABLE

NOT_IN_VIEW, UNMATCHED = -2, -1  # a row's answer besides a detection's index

if AVAILABLE:
    from numba import njit

    @njit(cache=True, inline="always")
    def _key(v):
        return np.int64(np.rint(v * 1000.0))

    @njit(cache=True)
    def _match(rows, i, keys, used):
        """The lowest free detection equal to rows[i] (now used), or UNMATCHED."""
        k0, k1, k2, k3 = _key(rows[i, 0]), _key(rows[i, 1]), _key(rows[i, 2]), _key(rows[i, 3])
        for j in range(keys.shape[0]):
            if not used[j] and keys[j, 0] == k0 and keys[j, 1] == k1 and keys[j, 2] == k2 and keys[j, 3] == k3:
                used[j] = True
                return j
        return -1

    @njit(cache=True)
    def _view(x, y, reach, viewed, disk, K):
        """`MapBelief._view_box`'s cells marked viewed: whether any was not before."""
        W, H = viewed.shape
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(reach)):
            return False
        x0, x1 = max(0, math.floor(x - reach) - 1), min(W, math.ceil(x + reach) + 2)
        y0, y1 = max(0, math.floor(y - reach) - 1), min(H, math.ceil(y + reach) + 2)
        if not (x0 < x1 and y0 < y1):
            return False
        from_disk = False
        ix, iy = 0, 0
        if x == math.floor(x) and y == math.floor(y):
            ix, iy = int(x), int(y)
            from_disk = x0 - ix >= -K and x1 - ix <= K + 1 and y0 - iy >= -K and y1 - iy <= K + 1
        newly = False
        for a in range(x0, x1):
            for b in range(y0, y1):
                if from_disk:
                    near = disk[a - ix + K, b - iy + K]
                else:
                    near = math.hypot(float(a) - x, float(b) - y) <= reach
                if near and not viewed[a, b]:
                    viewed[a, b] = True
                    newly = True
        return newly

    @njit(cache=True)
    def _fold(x, y, det, prior, seen, fov, blind, view_reach, viewed, disk, K):
        newly = False if blind else _view(x, y, view_reach, viewed, disk, K)
        keys = np.empty((det.shape[0], 4), np.int64)
        for j in range(det.shape[0]):
            for c in range(4):
                keys[j, c] = _key(det[j, c])
        used = np.zeros(det.shape[0], np.bool_)
        prior_j = np.empty(prior.shape[0], np.int64)
        n_prior = 0
        for i in range(prior.shape[0]):
            if math.hypot(prior[i, 0] - x, prior[i, 1] - y) <= prior[i, 2] + fov:
                prior_j[i] = _match(prior, i, keys, used)
                n_prior += 1
            else:
                prior_j[i] = -2
        seen_j = np.empty(seen.shape[0], np.int64)
        missed = 0
        for i in range(seen.shape[0]):
            if math.hypot(seen[i, 0] - x, seen[i, 1] - y) <= seen[i, 2] + fov:
                j = _match(seen, i, keys, used)
                seen_j[i] = j
                missed += j < 0
            else:
                seen_j[i] = -2
        unused = 0
        for j in range(det.shape[0]):
            unused += not used[j]
        return newly, prior_j, n_prior, seen_j, missed, used, unused


def fold(x: float, y: float, det: np.ndarray, prior: np.ndarray, seen: np.ndarray, fov: float, blind: bool,
         view_reach: float, viewed: np.ndarray, disk: np.ndarray, K: int):
    """One step: `viewed` marked in place (not when `blind`); (whether a cell was newly viewed, each a-priori
    row's answer, how many are in view, each seen row's answer, how many in view went unreported, each
    detection's use, how many were not used). An answer is the detection's index, UNMATCHED or NOT_IN_VIEW.
    The rows C-contiguous float64 (another layout would be another signature, compiled in flight)."""
    return _fold(float(x), float(y), det, prior, seen, float(fov), bool(blind), float(view_reach), viewed, disk,
                 int(K))


def warm() -> None:
    """Compile (or load from the cache) the kernel for the dtypes a step passes."""
    if not AVAILABLE:
        return
    rows = np.array([[1.0, 1.0, 1.0, 0.0]])
    fold(1.0, 1.0, rows, rows, rows, 1.0, False, 2.0, np.zeros((3, 3), np.bool_), np.ones((9, 9), np.bool_), 4)
