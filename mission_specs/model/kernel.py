"""The batch-first transition kernel both worlds step: the truth (N = 1) and the agent's model (N rollouts).

Cells are flat indices c = x * height + y. For a hazard map, `MapTables` precomputes per
cell what a step needs (inside a crater, inside dust, hazards in view), so stepping N
rollouts is a handful of array lookups. The truth world (`sitl_sim.world.DeliveryWorld`)
is the case N = 1; the companion's model calls the same kernel with its belief map.

Randomness is explicit: the kernel takes two uniforms per rollout and step, drawn by the
caller from its own seeded generator, which is what makes batch == scalar testable.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from mission_specs.model.hazards import CRATER, DUST, as_hazards
from mission_specs import Hazard

# Actions: 0 +x, 1 -x, 2 +y, 3 -y (the paper's 4-connected grid)
ACTIONS = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.int64)
N_ACTIONS = 4


@dataclass(frozen=True)
class Grid:
    width: int
    height: int

    @property
    def n_cells(self) -> int:
        return self.width * self.height

    def cell(self, x: int, y: int) -> int:
        return int(x) * self.height + int(y)

    def xy(self, c):
        if type(c) is int:  # one cell, as a step asks: Python's divmod, the same quotient and remainder
            return divmod(c, self.height)
        return np.divmod(c, self.height)

    def cell_xy(self) -> np.ndarray:
        """(C, 2) coordinates of every cell."""
        xs, ys = np.divmod(np.arange(self.n_cells), self.height)
        return np.column_stack([xs, ys]).astype(float)

    def next_cell_table(self) -> np.ndarray:
        """(C, 4) successor of each cell under each action; moves off the grid stay put. Made once per grid size
        (every episode's world and core asks for it), each caller given its own copy."""
        key = (self.width, self.height)
        if key not in _NEXT_CELL:
            _NEXT_CELL[key] = self._next_cell_table()
        return _NEXT_CELL[key].copy()

    def _next_cell_table(self) -> np.ndarray:
        xy = self.cell_xy().astype(np.int64)
        nxt = xy[:, None, :] + ACTIONS[None, :, :]
        nxt[..., 0] = np.clip(nxt[..., 0], 0, self.width - 1)
        nxt[..., 1] = np.clip(nxt[..., 1], 0, self.height - 1)
        return (nxt[..., 0] * self.height + nxt[..., 1]).astype(np.int32)


_NEXT_CELL: dict[tuple[int, int], np.ndarray] = {}
_TABLES: "OrderedDict[tuple, tuple]" = OrderedDict()  # MapTables.build's, least recently used first


@dataclass
class MapTables:
    """Per-cell lookups for one hazard map.

    in_crater[c]  any crater with |c - centre| < r           (a hit when entering c)
    in_dust[c]    any dust zone with |c - centre| < r        (actions may slip from c)
    fov_count[m][c]  hazards of kind m with |c - centre| <= r + fov   (the sensor's counts)
    """

    hazards: np.ndarray
    in_crater: np.ndarray
    in_dust: np.ndarray
    craters_fov: np.ndarray
    dust_fov: np.ndarray

    CHUNK_ELEMENTS = 1 << 21  # cells x hazards per block: bounds memory whatever the map (~50 MB of temporaries)
    # Tables of the maps built lately, by the map's bytes: in an experiment every strategy and both environments
    # start episode i from one map (the paired design), so a process meets each map several times
    CACHE_MAPS = 256

    @classmethod
    def build(cls, grid: Grid, hazards: np.ndarray, fov_radius: float) -> "MapTables":
        h = np.ascontiguousarray(hazards, float)
        key = (grid.width, grid.height, float(fov_radius), h.shape, h.tobytes())
        hit = _TABLES.get(key)
        if hit is None:
            hit = _TABLES[key] = cls._build(grid, hazards, fov_radius)
            if len(_TABLES) > cls.CACHE_MAPS:
                _TABLES.popitem(last=False)
        else:
            _TABLES.move_to_end(key)
        # each caller its own arrays (the cache's are never handed out), and the hazards it passed
        return cls(hazards, *(a.copy() for a in hit))

    @classmethod
    def _build(cls, grid: Grid, hazards: np.ndarray, fov_radius: float) -> tuple:
        W, H = grid.width, grid.height
        tables = {}
        for kind in (CRATER, DUST):
            h = hazards[hazards[:, 3].astype(int) == kind] if len(hazards) else hazards.reshape(0, 4)
            inside = np.zeros((W, H), np.int32)
            fov = np.zeros((W, H), np.int32)
            # a block of hazards at a time: (columns x hazards) arrays, bounded whatever the map
            block = max(1, cls.CHUNK_ELEMENTS // max(W, 1))
            for lo in range(0, len(h), block):
                part = h[lo:lo + block]
                inside += _disk_counts(part, part[:, 2], W, H, strict=True)
                fov += _disk_counts(part, part[:, 2] + fov_radius, W, H, strict=False)
            tables[kind] = inside.reshape(-1) > 0, fov.reshape(-1)
        (in_crater, cfov), (in_dust, dfov) = tables[CRATER], tables[DUST]
        return in_crater, in_dust, cfov, dfov


def _disk_counts(h: np.ndarray, reach: np.ndarray, W: int, H: int, strict: bool) -> np.ndarray:
    """(W, H) how many of the hazards `h` have each cell within `reach`: d < reach (strict) or d <= reach,
    with d = sqrt((x - hx)^2 + (y - hy)^2) evaluated in exactly those floats, so every cell's answer is the
    one measuring every cell against every hazard gives (what this did before: 4x slower at 120 hazards on
    50 x 50 cells, 4.5 ms a map; tests/mission_specs/test_map_tables.py holds the two equal).

    In a column the cells within reach of a hazard are one run of rows (d grows with |y - hy|, and each
    float operation rounds monotonically): estimated from hy -+ sqrt(reach^2 - dx^2), then each end moved
    until the exact comparison says it is the end, and the runs counted by a difference array."""
    if not len(h):
        return np.zeros((W, H), np.int32)
    hx, hy = h[None, :, 0], h[None, :, 1]
    dx2 = (np.arange(W, dtype=float)[:, None] - hx) ** 2  # (W, K), as the whole-grid form had it
    R = np.broadcast_to(reach[None, :], dx2.shape)

    def within(y):
        with np.errstate(invalid="ignore"):
            d = np.sqrt(dx2 + (y - hy) ** 2)
        return d < R if strict else d <= R

    with np.errstate(invalid="ignore"):
        half = np.sqrt(np.maximum(R * R - dx2, 0.0))
    top = np.float64(H + 1)  # rows past the grid's either side stand for "beyond": bounded, never NaN
    lo = np.clip(np.ceil(hy - half), -1.0, top)
    hi = np.clip(np.floor(hy + half), -2.0, top)
    while True:  # shrink each end to the first row inside, then grow it while the next row is inside too
        move = (lo <= hi) & ~within(lo)
        if not move.any():
            break
        lo = np.where(move, lo + 1, lo)
    while True:
        move = (hi >= lo) & ~within(hi)
        if not move.any():
            break
        hi = np.where(move, hi - 1, hi)
    while True:
        move = within(lo - 1) & (lo - 1 >= -1)
        if not move.any():
            break
        lo = np.where(move, lo - 1, lo)
        hi = np.where(move & (hi < lo), lo, hi)  # an empty run that grows down starts at its new row
    while True:
        move = within(hi + 1) & (hi + 1 <= top)
        if not move.any():
            break
        hi = np.where(move, hi + 1, hi)
        lo = np.where(move & (lo > hi), hi, lo)
    lo, hi = np.maximum(lo, 0).astype(np.int64), np.minimum(hi, H - 1).astype(np.int64)
    cols = np.broadcast_to(np.arange(W)[:, None], lo.shape)
    run = lo <= hi
    starts = np.bincount((cols[run] * (H + 1) + lo[run]), minlength=W * (H + 1))
    ends = np.bincount((cols[run] * (H + 1) + hi[run] + 1), minlength=W * (H + 1))
    return np.cumsum((starts - ends).reshape(W, H + 1), axis=1)[:, :H].astype(np.int32)


def noise_offsets(u, p):
    """Action offsets from uniforms: with probability p one of the other three actions.

    On the ring of 4 actions "one of the other three" is an offset 1, 2 or 3; one uniform
    serves both draws: u < p selects, and u / p (uniform on [0, 1) given the selection)
    picks the offset. Vectorized over any shape, so rollouts draw all steps at once.
    """
    u = np.asarray(u)
    if np.ndim(p) == 0:
        if p <= 1e-300:  # 3 / p would overflow; a slip this rare is never drawn anyway
            return np.zeros(u.shape, np.int32)
        off = np.minimum((u * (3.0 / p)).astype(np.int32), 2) + 1
        return np.where(u < p, off, 0).astype(np.int32)
    # one probability per rollout (the last axis): rollouts that sampled their own motion model
    p = np.asarray(p, u.dtype if u.dtype.kind == "f" else float)  # stay in the uniforms' precision
    off = np.minimum((u * (3.0 / np.where(p > 0, p, 1.0)).astype(p.dtype)).astype(np.int32), 2) + 1
    return np.where(u < p, off, 0).astype(np.int32)


def step_cells(cells, actions, act_offset, dust_offset, in_dust, next_cell, map_offset=None):
    """The move: actuation noise everywhere, then inside dust a second slip of the result.

    With `map_offset` each rollout reads its own map: in_dust is then M maps' tables flattened,
    and rollout i looks up cell c at map_offset[i] + c.
    """
    dust = np.take(in_dust, cells if map_offset is None else cells + map_offset)
    a = (actions + act_offset + dust * dust_offset) & (N_ACTIONS - 1)
    return np.take(next_cell.reshape(-1), cells * N_ACTIONS + a)


def transition(cells, actions, u_act, u_dust, in_dust, next_cell, action_noise, dust_slip):
    """One step of N vehicles: cells (N,), commanded actions (N,), two uniforms each -> new cells.

    Actuation noise (action_noise) applies everywhere; inside dust the (possibly already
    perturbed) action slips again with probability dust_slip. Hits, counts and reaching
    are read off the new cells by the caller from MapTables, so the kernel does only what
    must be sequential.
    """
    return step_cells(cells, actions, noise_offsets(u_act, action_noise), noise_offsets(u_dust, dust_slip),
                      in_dust, next_cell)


def noise_offset_one(u: float, p: float) -> int:
    """`noise_offsets` of one uniform against one probability, in Python floats: the same IEEE operations
    (u < p, then u * (3 / p) truncated), so the same offset, without a dozen array calls per step."""
    if p <= 1e-300 or not u < p:
        return 0
    return min(int(u * (3.0 / p)), 2) + 1


def transition_one(cell: int, action: int, u_act: float, u_dust: float, in_dust: np.ndarray, next_cell: np.ndarray,
                   action_noise: float, dust_slip: float) -> int:
    """`transition` for one vehicle (the truth world's N = 1), in scalars: the same cell from the same uniforms
    (tests/model/test_kernel_scalar.py holds the two equal)."""
    a = action + noise_offset_one(u_act, action_noise)
    if in_dust[cell]:
        a += noise_offset_one(u_dust, dust_slip)
    return int(next_cell[cell, a & (N_ACTIONS - 1)])


def greedy_action_towards(x: int, y: int, tx: int, ty: int) -> int:
    """The rule for a target that is no spec goal: step along the axis with the larger gap."""
    dx, dy = tx - x, ty - y
    if dx == 0 and dy == 0:
        return 0
    if abs(dx) >= abs(dy):
        return 0 if dx > 0 else 1
    return 2 if dy > 0 else 3


def detections(hazards: np.ndarray, x: float, y: float, fov_radius: float,
               objects: list | None = None) -> tuple[Hazard, ...]:
    """Hazards the sensor reports from (x, y): every hazard with distance <= r + fov. `objects`: a list as long
    as `hazards`, None where a row's Hazard is not made yet, kept by a caller that reports from one map many
    times; each row's Hazard is then made once (a frozen dataclass costs about 2 us to build, and a step in
    view of ten hazards built ten)."""
    if not len(hazards):
        return ()
    d = np.hypot(hazards[:, 0] - x, hazards[:, 1] - y)
    seen = d <= hazards[:, 2] + fov_radius
    if objects is None:
        return as_hazards(hazards[seen])
    out = []
    for i in np.flatnonzero(seen).tolist():
        if objects[i] is None:
            objects[i] = as_hazards(hazards[i:i + 1])[0]
        out.append(objects[i])
    return tuple(out)
