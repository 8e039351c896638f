"""What the experience buffer is made of: the chosen goal's rollouts as per-step predicted counts in view.

For the chosen goal's n rollouts, step k = 1..T: the craters and dust zones in view from the rollout's cell
on its sampled map, and whether the rollout is still running (a rollout that delivers or breaks at step k
ends there, and so would the episode: the vehicle is not observed at k, so it counts up to k - 1 only).
The numpy path reads them off the whole (T, n) path with fancy indexing, several passes and a copy each;
the compiled path in one pass (`_gather`), the same numbers (tests/companion/test_experience.py).
"""
from __future__ import annotations

import numpy as np

from companion.rollout_kernel import AVAILABLE

if AVAILABLE:
    from numba import njit

    _BLOCK = 32  # rollouts read side by side, so that each output row is written in runs, not one cell apart

    @njit(cache=True)
    def _gather(path, col0, n, map_off, craters_fov, dust_fov, reach_step, final_hits, done_step, breaking, steps,
                craters, dust, alive):
        last = np.empty(_BLOCK, np.int64)
        off = np.empty(_BLOCK, np.int64)
        for b0 in range(0, n, _BLOCK):
            b1 = min(b0 + _BLOCK, n)
            for c in range(b0, b1):
                i = col0 + c
                ended = reach_step[i] <= steps or final_hits[i] >= breaking
                last[c - b0] = done_step[i] - (1 if ended else 0)
                off[c - b0] = map_off[i] if map_off.shape[0] else 0
            for k in range(steps):
                for c in range(b0, b1):
                    cell = off[c - b0] + path[col0 + c, k]
                    craters[k, c] = craters_fov[cell]
                    dust[k, c] = dust_fov[cell]
                    alive[k, c] = k + 1 <= last[c - b0]


def samples(ro, j: int, tables, steps: int, breaking_hits: int, compiled: bool = False, lookup: bool = True):
    """({"craters": (T, n), "dust": (T, n)} predicted counts in view, alive (T, n)) of goal column j's rollouts.
    Tables drawn straight from the belief (`belief_kernel.DrawnTables`) look the counts up where the rollouts
    went, unless `lookup` is False."""
    if compiled and lookup and hasattr(tables, "samples"):
        return tables.samples(ro, j, steps, breaking_hits)
    if compiled and AVAILABLE and ro.path.T.flags.c_contiguous:
        n = ro.n
        craters, dust = np.empty((steps, n), np.int64), np.empty((steps, n), np.int64)
        alive = np.empty((steps, n), np.bool_)
        no_off = np.zeros(0, np.int32)
        _gather(ro.path.T, j * n, n, no_off if ro.map_offset is None else ro.map_offset, tables.craters_fov,
                tables.dust_fov, ro.reach_step, ro.final_hits, ro.done_step, int(breaking_hits), int(steps), craters,
                dust, alive)
        return {"craters": craters, "dust": dust}, alive
    cols = ro.columns(j)
    P = ro.path[:, cols]
    ended = (ro.reach_step[cols] <= steps) | (ro.final_hits[cols] >= breaking_hits)
    last_seen = ro.done_step[cols] - ended
    alive = np.arange(1, steps + 1)[:, None] <= last_seen[None, :]
    if ro.map_offset is not None:
        P = P + ro.map_offset[cols]
    return {"craters": tables.craters_fov[P], "dust": tables.dust_fov[P]}, alive


def warm() -> None:
    """Compile (or load from the cache) the kernel for the dtypes an assessment passes."""
    if not AVAILABLE:
        return
    path = np.zeros((2, 3), np.int32)
    fov = np.zeros(4, np.int32)
    i64 = np.ones(2, np.int64)
    for off in (np.zeros(0, np.int32), np.zeros(2, np.int32)):
        _gather(path, 0, 2, off, fov, fov, i64, i64, i64, 5, 3, np.empty((3, 2), np.int64), np.empty((3, 2), np.int64),
                np.empty((3, 2), np.bool_))
