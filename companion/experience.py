"""What the experience buffer is made of: the chosen goal's rollouts as per-step predicted counts in view.

For the chosen goal's n rollouts, step k = 1..T: the craters and dust zones in view from the rollout's cell
on its sampled map, and whether the rollout is still running (a rollout that delivers or breaks at step k
ends there, and so would the episode: the vehicle is not observed at k, so it counts up to k - 1 only).
The numpy path reads them off the whole (T, n) path with fancy indexing, several passes and a copy each;
the compiled path in one pass (`_gather`), the same numbers (tests/companion/test_experience.py), and for
the watch a few rows at a time as it reads them (`ExperienceRows`).
"""
from __future__ import annotations

import numpy as np

from companion.rollout_kernel import AVAILABLE

if AVAILABLE:
    from numba import njit

    _BLOCK = 32  # rollouts read side by side, so that each output row is written in runs, not one cell apart

    @njit(cache=True)
    def _gather(path, col0, n, map_off, craters_fov, dust_fov, reach_step, final_hits, done_step, breaking, steps,
                k0, k1, craters, dust, alive):
        """Rows k0..k1 - 1 (of `steps`) of rollouts col0..col0 + n - 1 into craters, dust, alive (k1 - k0, n)."""
        last = np.empty(_BLOCK, np.int64)
        off = np.empty(_BLOCK, np.int64)
        for b0 in range(0, n, _BLOCK):
            b1 = min(b0 + _BLOCK, n)
            for c in range(b0, b1):
                i = col0 + c
                ended = reach_step[i] <= steps or final_hits[i] >= breaking
                last[c - b0] = done_step[i] - (1 if ended else 0)
                off[c - b0] = map_off[i] if map_off.shape[0] else 0
            for k in range(k0, k1):
                for c in range(b0, b1):
                    cell = off[c - b0] + path[col0 + c, k]
                    craters[k - k0, c] = craters_fov[cell]
                    dust[k - k0, c] = dust_fov[cell]
                    alive[k - k0, c] = k + 1 <= last[c - b0]


# rows made at a time: the watch reads them in order, one a step, and most are never read. Up to CHUNK, and
# no more than CHUNK_COUNTS counts per marginal, so that the step that makes a chunk stays short (1000
# rollouts: a row a step, ~25 us in flight, where the tables it reads from are no longer in the caches)
CHUNK, CHUNK_COUNTS = 16, 1024


class ExperienceRows:
    """The experience buffer's rows made as the watch reads them: row k - 1 (the counts in view k steps after
    the assessment, and which rollouts still run) of both marginals comes from a compiled pass over a few steps
    at a time. Making all T rows at the assessment was a quarter of a 1000-rollout one (4 MB written), and the
    next assessment comes long before most of them are read. `fill(k0, k1, craters, dust, alive)` writes rows
    k0..k1 - 1; it must read only what this object holds (copies), since the tables it came from are
    overwritten by the next draw, which an ask (`EtGoaCore.ask`) may make before this mission's next step."""

    _ROW = {"craters": 0, "dust": 1}  # the marginals it makes (an Observation's field names)

    def __init__(self, n: int, horizon: int, fill):
        self.n, self.horizon, self._fill = n, horizon, fill
        self._k0, self._k1 = 0, 0  # the chunk held: rows _k0.._k1 - 1
        self._buffers = None  # (craters, dust, alive), (CHUNK, n) each: filled again for each chunk

    def _chunk(self, i: int) -> tuple:
        """The chunk holding row i (0-based). A row read is valid until the next read of another chunk: the
        buffers are written again rather than allocated (fresh pages cost more than the gather)."""
        if not self._k0 <= i < self._k1:
            if self._buffers is None:
                size = max(min(CHUNK, CHUNK_COUNTS // max(self.n, 1), self.horizon), 1)
                self._buffers = (np.empty((size, self.n), np.int64), np.empty((size, self.n), np.int64),
                                 np.empty((size, self.n), np.bool_))
            k0 = min(i, max(self.horizon - len(self._buffers[2]), 0))  # a whole chunk, ending at the horizon
            k1 = k0 + len(self._buffers[2])
            self._fill(k0, k1, *self._buffers)
            self._k0, self._k1 = k0, k1
        return self._buffers

    def values(self, marginal: str, k: int) -> np.ndarray:
        """(n,) predicted counts of `marginal` k steps after the assessment (1 <= k <= horizon)."""
        return self._chunk(k - 1)[self._ROW[marginal]][k - 1 - self._k0]

    def alive(self, k: int) -> np.ndarray:
        """(n,) which rollouts still run k steps after the assessment."""
        return self._chunk(k - 1)[2][k - 1 - self._k0]

    def whole(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(`samples`' dict of (T, n) counts, alive (T, n)): every row at once."""
        rows = tuple(np.empty((self.horizon, self.n), dt) for dt in (np.int64, np.int64, np.bool_))
        self._fill(0, self.horizon, *rows)
        return {"craters": rows[0], "dust": rows[1]}, rows[2]


class ArrayRows:
    """`ExperienceRows`' reading of whole (T, n) arrays, any marginals (made already, e.g. thinned in dust)."""

    def __init__(self, samples: dict[str, np.ndarray], alive: np.ndarray):
        self.samples = {m: np.ascontiguousarray(v) for m, v in samples.items()}
        self._alive = np.ascontiguousarray(alive, np.bool_)
        self.horizon, self.n = self._alive.shape

    def values(self, marginal: str, k: int) -> np.ndarray:
        return self.samples[marginal][k - 1]

    def alive(self, k: int) -> np.ndarray:
        return self._alive[k - 1]

    def whole(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        return self.samples, self._alive


def rows_for(ro, j: int, tables, steps: int, breaking_hits: int, compiled: bool = False):
    """Goal column j's experience buffer as the predictives read it: on the compiled path `ExperienceRows` (made
    as they are read), else `ArrayRows` of `samples`."""
    if compiled and AVAILABLE and ro.path.T.flags.c_contiguous:
        if hasattr(tables, "rows"):
            return tables.rows(ro, j, steps, breaking_hits)
        return rows_of_tables(ro, j, tables.craters_fov, tables.dust_fov, steps, breaking_hits)
    return ArrayRows(*samples(ro, j, tables, steps, breaking_hits, compiled))


def rows_of_tables(ro, j: int, craters_fov: np.ndarray, dust_fov: np.ndarray, steps: int, breaking_hits: int,
               keep: bool = True):
    """`ExperienceRows` read off whole counts in view; `keep`: of copies of them (a sampled belief's arrays are
    the next draw's), for rows read later."""
    n = ro.n
    path = np.ascontiguousarray(ro.path.T)  # a view unless the path came from the numpy rollouts
    map_off = np.zeros(0, np.int32) if ro.map_offset is None else ro.map_offset
    if keep:
        craters_fov, dust_fov = craters_fov.copy(), dust_fov.copy()
    args = (path, j * n, n, map_off, craters_fov, dust_fov, ro.reach_step, ro.final_hits, ro.done_step,
            int(breaking_hits), int(steps))
    return ExperienceRows(n, int(steps), lambda k0, k1, c, d, a: _gather(*args, k0, k1, c, d, a))


def samples(ro, j: int, tables, steps: int, breaking_hits: int, compiled: bool = False, lookup: bool = True):
    """({"craters": (T, n), "dust": (T, n)} predicted counts in view, alive (T, n)) of goal column j's rollouts.
    Tables drawn straight from the belief (`belief_kernel.DrawnTables`) look the counts up where the rollouts
    went, unless `lookup` is False."""
    if compiled and lookup and hasattr(tables, "samples"):
        return tables.samples(ro, j, steps, breaking_hits)
    if compiled and AVAILABLE and ro.path.T.flags.c_contiguous:
        return rows_of_tables(ro, j, tables.craters_fov, tables.dust_fov, steps, breaking_hits, keep=False).whole()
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
        _gather(path, 0, 2, off, fov, fov, i64, i64, i64, 5, 3, 0, 3, np.empty((3, 2), np.int64), np.empty((3, 2), np.int64),
                np.empty((3, 2), np.bool_))
