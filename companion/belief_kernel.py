"""The compiled path from the map belief to the rollouts' per-cell tables in one call, no map samples between.

`MapBelief.sample` draws M maps (an (M, P) keep mask and dense (M, W, H) unmapped counts per kind),
then `companion.map_kernel.sampled_tables` stamps every sample's hazards afresh. At 25 rollouts that
was most of an assessment. Here what does not change between assessments of one belief version is
worked out once (`TablePlan`): the tables of the seen hazards plus every prior hazard a sample can
keep, each prior hazard's row spans, the stamp of an unmapped hazard, and the cumulative hazard of
the unseen cells. Per sample the kernel then copies the shared tables, takes out the spans of the
prior hazards the sample dropped, and stamps in its unmapped and relocated hazards.

Unmapped hazards, drawn sparsely. Per unseen cell j the count is Poisson(Gamma(shape_j, rate_j)),
P(0) = p0_j = (rate_j / (1 + rate_j))^shape_j, independently over cells. With h_j = -log p0_j and
H_j = h_1 + ... + h_j, P(cells 1..j all zero) = exp(-H_j), so the first non-zero cell is the first j
with H_j > E, E ~ Exp(1); after a non-zero cell at j the next is the first j' with H_j' - H_j > E',
E' ~ Exp(1) afresh (the cells are independent), and a non-zero cell's count is drawn from the
negative binomial conditioned on >= 1. The same distribution as one draw per cell (the numpy path's
gamma and Poisson, `map_kernel.unmapped_counts`' inversion), from a handful of uniforms per sample
rather than one per unseen cell (tests/companion/test_belief_kernel.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.rollout_kernel import AVAILABLE

if AVAILABLE:
    from numba import njit

    from companion.map_kernel import _all_spans
    from companion.rollout_kernel import _GAMMA, _mix

    _F53 = 1.0 / 9007199254740992.0

    @njit(cache=True, inline="always")
    def _exp1(state):
        return -np.log1p(-np.float64(_mix(state) >> np.uint64(11)) * _F53)

    @njit(cache=True, inline="always")
    def _add_spans(arr, base, xs, los, his, b, e, H, d):
        for s in range(b, e):
            row = base + xs[s] * H
            for y in range(los[s], his[s] + 1):
                arr[row + y] += d

    @njit(cache=True, inline="always")
    def _stamp(arr, base, cell, xs, los, his, n_spans, k, W, H, d):
        """An unmapped hazard on `cell`: the stamp's spans (relative to (k, k)), clipped to the grid."""
        x, y = cell // H, cell % H
        for s in range(n_spans):
            cx = x + xs[s] - k
            if 0 <= cx < W:
                lo, hi = max(y + los[s] - k, 0), min(y + his[s] - k, H - 1)
                row = base + cx * H
                for yy in range(lo, hi + 1):
                    arr[row + yy] += d

    @njit(cache=True, inline="always")
    def _inside_at(inside, counts, vbase, cbase, cell, xs, los, his, n_spans, k, W, H):
        """inside = counts > 0 over an unmapped hazard's inside stamp on `cell` (clipped as `_stamp` clips)."""
        x, y = cell // H, cell % H
        for s in range(n_spans):
            cx = x + xs[s] - k
            if 0 <= cx < W:
                lo, hi = max(y + los[s] - k, 0), min(y + his[s] - k, H - 1)
                for yy in range(lo, hi + 1):
                    inside[vbase + cx * H + yy] = counts[cbase + cx * H + yy] > 0

    @njit(cache=True, inline="always")
    def _inside_spans(inside, counts, vbase, cbase, xs, los, his, b, e, H):
        for s in range(b, e):
            row = xs[s] * H
            for y in range(los[s], his[s] + 1):
                inside[vbase + row + y] = counts[cbase + row + y] > 0

    @njit(cache=True)
    def _draw(M, cum_h, shape, rate, h, unseen, rel_m, rel_cell, rel_kind, seed, st_start, st_cell, st_n, record):
        """Every sample's unmapped and relocated hazards, slot m * 2 + kind from st_start[slot] in st_cell / st_n;
        returns how many. Past the arrays' length nothing is written: the caller grows them and draws again, the
        same hazards from the same seed. `record` (M, 2, C), unless empty, counts them per sample, kind and cell."""
        U = unseen.shape[0]
        cap = st_cell.shape[0]
        keep_record = record.shape[0] > 0
        state = _mix(seed)
        r, t = 0, 0
        for m in range(M):
            r0 = r
            while r < rel_m.shape[0] and rel_m[r] == m:
                r += 1
            for kind in range(2):
                st_start[m * 2 + kind] = t
                total = cum_h[kind, U - 1] if U else 0.0
                state += _GAMMA
                e = _exp1(state)
                while e < total:
                    lo, hi = 0, U - 1  # the first cell with cum_h > e
                    while lo < hi:
                        mid = (lo + hi) // 2
                        if cum_h[kind, mid] > e:
                            hi = mid
                        else:
                            lo = mid + 1
                    j = lo
                    state += _GAMMA
                    u = np.float64(_mix(state) >> np.uint64(11)) * _F53
                    # P(0) and 1 / (1 + rate) here, not for every unseen cell in `plan`: a few cells are drawn
                    p0, q = np.exp(-h[kind, j]), 1.0 / (1.0 + rate[kind, j])
                    x = p0 + u * (1.0 - p0)  # the count's CDF beyond P(0): a count >= 1
                    pmf, cdf, n = p0, p0, 0
                    while x >= cdf and pmf > 1e-300:
                        pmf *= (shape[kind, j] + n) / (n + 1.0) * q
                        n += 1
                        cdf += pmf
                    n = max(n, 1)
                    if t < cap:
                        st_cell[t], st_n[t] = unseen[j], n
                        if keep_record:
                            record[m, kind, unseen[j]] += n
                    t += 1
                    state += _GAMMA
                    e = cum_h[kind, j] + _exp1(state)
                for s in range(r0, r):
                    if rel_kind[s] == kind:
                        if t < cap:
                            st_cell[t], st_n[t] = rel_cell[s], 1
                            if keep_record:
                                record[m, kind, rel_cell[s]] += 1
                        t += 1
        st_start[2 * M] = t
        return t

    @njit(cache=True)
    def _tables(prior_in, old_in, fresh, varies, pkind, hz_cost, in_xs, in_los, in_his, in_start, vw_xs, vw_los,
                vw_his, vw_start, base_inside, base_view, unit_rep, ui_ptr, ui_idx, ui_val, uv_ptr, uv_idx, uv_val,
                st_in_xs, st_in_los, st_in_his, st_vw_xs, st_vw_los, st_vw_his, k, stamp_cost, W, H,
                st_start, st_cell, st_n, old_start, old_cell, old_n, counts, in_crater, in_dust, craters_fov, dust_fov):
        """Both kinds' tables of every sample, (M * C,) each, with the inside counts they come from `counts`
        (M * 2 * C,): from the units (or, without units, the prior hazards) sample m keeps, prior_in, and the
        hazards drawn for it (`_draw`'s st_*).

        A sample's tables are either made from the shared ones (the plan's base: the seen hazards and every
        prior hazard a sample can keep) less what it dropped plus what was drawn for it, or, unless `fresh`,
        changed from the last draw's tables the arrays still hold (old_in, old_*): the units kept in one draw
        and not the other, the last draw's hazards out and this one's in, so only the cells those touch are
        written. The same integers either way; the second wherever it touches fewer cells."""
        M, P = prior_in.shape
        C = W * H
        n_units = unit_rep.shape[0]
        n_in, n_vw = st_in_xs.shape[0], st_vw_xs.shape[0]
        for m in range(M):
            for kind in range(2):
                inside = in_crater if kind == 0 else in_dust
                view = craters_fov if kind == 0 else dust_fov
                slot = m * 2 + kind
                vbase, cbase = m * C, slot * C
                rebuild = fresh
                if not rebuild:  # the cells a change would touch, against a new copy's 3 C
                    cost = (old_start[slot + 1] - old_start[slot] + st_start[slot + 1] - st_start[slot]) * stamp_cost
                    for g in range(n_units):
                        if prior_in[m, unit_rep[g]] != old_in[m, unit_rep[g]]:
                            q = g * 2 + kind
                            cost += ui_ptr[q + 1] - ui_ptr[q] + uv_ptr[q + 1] - uv_ptr[q]
                    for j in range(P if n_units == 0 else 0):
                        if varies[j] and pkind[j] == kind and prior_in[m, j] != old_in[m, j]:
                            cost += hz_cost[j]
                    rebuild = cost > 2 * C
                if rebuild:
                    counts[cbase:cbase + C] = base_inside[kind]
                    view[vbase:vbase + C] = base_view[kind]
                else:
                    for t in range(old_start[slot], old_start[slot + 1]):  # the last draw's hazards out
                        _stamp(counts, cbase, old_cell[t], st_in_xs, st_in_los, st_in_his, n_in, k, W, H, -old_n[t])
                        _stamp(view, vbase, old_cell[t], st_vw_xs, st_vw_los, st_vw_his, n_vw, k, W, H, -old_n[t])
                # what this sample keeps otherwise than the tables it starts from (the base keeps everything)
                for g in range(n_units):
                    now = prior_in[m, unit_rep[g]]
                    if (now if rebuild else now == old_in[m, unit_rep[g]]):
                        continue
                    d = 1 if now else -1
                    q = g * 2 + kind
                    for e in range(ui_ptr[q], ui_ptr[q + 1]):
                        counts[cbase + ui_idx[e]] += d * ui_val[e]
                    for e in range(uv_ptr[q], uv_ptr[q + 1]):
                        view[vbase + uv_idx[e]] += d * uv_val[e]
                for j in range(P if n_units == 0 else 0):
                    if not varies[j] or pkind[j] != kind:
                        continue
                    now = prior_in[m, j]
                    if (now if rebuild else now == old_in[m, j]):
                        continue
                    d = 1 if now else -1
                    _add_spans(counts, cbase, in_xs, in_los, in_his, in_start[j], in_start[j + 1], H, d)
                    _add_spans(view, vbase, vw_xs, vw_los, vw_his, vw_start[j], vw_start[j + 1], H, d)
                for t in range(st_start[slot], st_start[slot + 1]):  # this draw's hazards in
                    _stamp(counts, cbase, st_cell[t], st_in_xs, st_in_los, st_in_his, n_in, k, W, H, st_n[t])
                    _stamp(view, vbase, st_cell[t], st_vw_xs, st_vw_los, st_vw_his, n_vw, k, W, H, st_n[t])
                if rebuild:
                    for c in range(C):
                        inside[vbase + c] = counts[cbase + c] > 0
                    continue
                # inside again where a count changed
                for g in range(n_units):
                    if prior_in[m, unit_rep[g]] != old_in[m, unit_rep[g]]:
                        q = g * 2 + kind
                        for e in range(ui_ptr[q], ui_ptr[q + 1]):
                            inside[vbase + ui_idx[e]] = counts[cbase + ui_idx[e]] > 0
                for j in range(P if n_units == 0 else 0):
                    if varies[j] and pkind[j] == kind and prior_in[m, j] != old_in[m, j]:
                        _inside_spans(inside, counts, vbase, cbase, in_xs, in_los, in_his, in_start[j],
                                      in_start[j + 1], H)
                for t in range(old_start[slot], old_start[slot + 1]):
                    _inside_at(inside, counts, vbase, cbase, old_cell[t], st_in_xs, st_in_los, st_in_his, n_in, k,
                               W, H)
                for t in range(st_start[slot], st_start[slot + 1]):
                    _inside_at(inside, counts, vbase, cbase, st_cell[t], st_in_xs, st_in_los, st_in_his, n_in, k,
                               W, H)

    @njit(cache=True)
    def _base(unit, n_units, in_xs, in_los, in_his, in_start, vw_xs, vw_los, vw_his, vw_start, kinds, H, C):
        """(n_units, 2, C) inside counts and in-view counts of the rows of each unit (-1: none)."""
        inside = np.zeros((n_units, 2, C), np.int32)
        view = np.zeros((n_units, 2, C), np.int32)
        for j in range(unit.shape[0]):
            g = unit[j]
            if g >= 0:
                kd = kinds[j]
                _add_spans(inside[g, kd], 0, in_xs, in_los, in_his, in_start[j], in_start[j + 1], H, 1)
                _add_spans(view[g, kd], 0, vw_xs, vw_los, vw_his, vw_start[j], vw_start[j + 1], H, 1)
        return inside, view


@dataclass
class TablePlan:
    """What every sample of one belief version shares (see the module doc)."""

    W: int
    H: int
    pkind: np.ndarray  # (P,) prior hazards' kinds
    varies: np.ndarray  # (P,) bool: a sample may drop it (false: dropped in every sample, or kept in every one)
    prior_spans: tuple  # (xs, los, his, start) inside, then in view, of the prior hazards
    base_inside: np.ndarray  # (2, C) int32: seen hazards and the prior hazards a sample can keep, inside counts
    base_view: np.ndarray  # (2, C) int32: the same, in view
    units: tuple  # (a column of each unit (U,), then per unit and kind (slot u * 2 + kind) its non-zero inside
    #               counts (pointers, cells, counts) and in-view counts (pointers, cells, counts)); no units: empty
    hz_cost: np.ndarray  # (P,) cells a prior hazard's spans cover, inside and in view
    stamp: tuple  # an unmapped hazard's spans relative to (k, k): (in xs, los, his, view xs, los, his, k)
    stamp_cost: int  # cells its stamp covers, inside and in view
    cum_h: np.ndarray  # (2, U) cumulative -log P(no unmapped hazard) over the unseen cells
    shape: np.ndarray  # (2, U) Gamma shapes
    rate: np.ndarray  # (2, U) Gamma rates
    h: np.ndarray  # (2, U) -log P(no unmapped hazard) per cell (P(none) itself is needed only where one is drawn)
    unseen: np.ndarray  # (U,) cells
    hazards_key: tuple = ()  # what the hazard part (all above but the rates) was made from


def plan(seen: np.ndarray, prior: np.ndarray, dropped_always: np.ndarray, size, unmapped_r: float, fov: float,
         rates, unseen: np.ndarray, unit_of: np.ndarray | None = None, previous: TablePlan | None = None) -> TablePlan:
    """The shared part of one belief version's tables: hazards (K, 4), `dropped_always` (P,) prior hazards no
    sample keeps, `rates` per kind (shape, rate) over the unseen cells, `unit_of` (P,) which unit of hazards
    kept or dropped together each prior hazard is in (None: each on its own). The hazard part is taken from
    `previous` when made from the same hazards: most steps only view new cells, which changes the rates alone."""
    key = (seen.tobytes(), prior.tobytes(), dropped_always.tobytes(), None if unit_of is None else unit_of.tobytes(),
           tuple(size), float(unmapped_r), float(fov))
    if previous is not None and previous.hazards_key == key:
        part = previous
    else:
        part = _hazard_part(seen, prior, dropped_always, size, unmapped_r, fov, unit_of)
    shape = np.ascontiguousarray(np.stack([r[0] for r in rates]), float).reshape(2, -1)
    rate = np.ascontiguousarray(np.stack([r[1] for r in rates]), float).reshape(2, -1)
    h = shape * np.log1p(1.0 / rate)  # -log p0
    return TablePlan(part.W, part.H, part.pkind, part.varies, part.prior_spans, part.base_inside, part.base_view,
                     part.units, part.hz_cost, part.stamp, part.stamp_cost, np.cumsum(h, axis=1), shape, rate, h,
                     np.asarray(unseen, np.int64), key)


def _hazard_part(seen, prior, dropped_always, size, unmapped_r, fov, unit_of) -> TablePlan:
    """A `TablePlan` without the rates (None there)."""
    W, H = size
    C = W * H
    rows = np.ascontiguousarray(np.vstack([seen.reshape(-1, 4), prior.reshape(-1, 4)]), float)
    kinds = rows[:, 3].astype(np.int64)
    s_in = _all_spans(rows, 0.0, True, W, H)
    s_vw = _all_spans(rows, float(fov), False, W, H)
    S = len(seen)
    # the seen hazards are unit 0, the prior ones a sample can keep unit 1 (or their own units), the rest none
    everything = np.concatenate([np.zeros(S, np.int64), np.where(dropped_always, -1, 1)])
    seen_part, prior_part = _base(everything, 2, *s_in, *s_vw, kinds, H, C)
    # int32 as the per-sample tables are: copied into each sample, so half the bytes of a default sum
    base_inside, base_view = seen_part.sum(axis=0, dtype=np.int32), prior_part.sum(axis=0, dtype=np.int32)
    units = (np.zeros(0, np.int64),) + _sparse(np.zeros((0, 2, C), np.int32)) + _sparse(np.zeros((0, 2, C), np.int32))
    if unit_of is not None and len(prior):
        ids, rep, unit = np.unique(np.where(dropped_always, -1, unit_of), return_index=True, return_inverse=True)
        keep = ids >= 0
        renumber = np.cumsum(keep) - 1
        unit = np.where(keep[unit], renumber[unit], -1)
        u_in, u_vw = _base(np.concatenate([np.full(S, -1, np.int64), unit]), int(keep.sum()), *s_in, *s_vw,
                           kinds, H, C)
        units = (rep[keep].astype(np.int64),) + _sparse(u_in) + _sparse(u_vw)
    # the prior rows' spans, renumbered from 0
    prior_spans = []
    for xs, los, his, start in (s_in, s_vw):
        b = start[S]
        prior_spans.extend([xs[b:start[-1]], los[b:start[-1]], his[b:start[-1]], start[S:] - b])
    k = int(np.ceil(unmapped_r + fov)) + 1
    centre = np.array([[float(k), float(k), unmapped_r, 0.0]])
    st_in = _all_spans(centre, 0.0, True, 2 * k + 1, 2 * k + 1)
    st_vw = _all_spans(centre, float(fov), False, 2 * k + 1, 2 * k + 1)
    stamp = tuple(a[:st[3][1]] for st in (st_in, st_vw) for a in st[:3]) + (k,)
    stamp_cost = int((stamp[2] - stamp[1] + 1).sum() + (stamp[5] - stamp[4] + 1).sum())
    hz_cost = np.zeros(len(prior), np.int64)
    for _, los, his, start in (prior_spans[:4], prior_spans[4:]):
        if len(los):
            hz_cost += np.bincount(np.repeat(np.arange(len(prior)), np.diff(start)), weights=his - los + 1,
                                   minlength=len(prior)).astype(np.int64)
    return TablePlan(W, H, prior[:, 3].astype(np.int64), ~dropped_always, tuple(prior_spans), base_inside, base_view,
                     units, hz_cost, stamp, stamp_cost, None, None, None, None, None)


def _sparse(dense: np.ndarray) -> tuple:
    """(U, 2, C) counts as (pointers (2U + 1,), cells, counts) of their non-zero entries, slot u * 2 + kind."""
    rows = dense.reshape(-1, dense.shape[-1])
    nz = rows != 0
    ptr = np.concatenate([[0], np.cumsum(nz.sum(axis=1))]).astype(np.int64)
    return ptr, np.nonzero(nz)[1].astype(np.int64), rows[nz].astype(np.int32)


NO_RELOCATION = (np.zeros(0, np.int64),) * 3


class TableBuffers:
    """One belief's last draw of tables, kept so that the next draw writes only the cells where it differs
    (`_tables`): at 25 rollouts copying every sample's tables whole was a third of an assessment. The
    `SampledTables` a draw returns are these arrays: valid until the next draw into the same buffers."""

    def __init__(self):
        self.base = None  # the plan's base_inside the arrays were made against (a new hazard part: made afresh)
        self.M = -1
        self.st = self.old = (np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64))

    def holds(self, p: TablePlan, M: int) -> bool:
        return self.base is p.base_inside and self.M == M

    def allocate(self, p: TablePlan, M: int) -> None:
        C = p.W * p.H
        self.base, self.M = p.base_inside, M
        self.tables = (np.empty(M * C, np.bool_), np.empty(M * C, np.bool_), np.empty(M * C, np.int32),
                       np.empty(M * C, np.int32))
        self.counts = np.empty(M * 2 * C, np.int32)
        self.prior_in = np.zeros((M, len(p.varies)), np.bool_)
        cap = max(64, 8 * M)
        self.st = (np.zeros(2 * M + 1, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64))
        self.old = (np.zeros(2 * M + 1, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64))


def sampled_tables(p: TablePlan, prior_in: np.ndarray, relocated, rng: np.random.Generator, record: bool = False,
                   buffers: TableBuffers | None = None):
    """The `SampledTables` of M samples: prior_in (M, P) the prior hazards each keeps, `relocated` (sample, cell,
    kind) arrays of the moved hazards in sample order, one draw of `rng` for the unmapped hazards' stream.
    With `record`, also the (M, 2, W, H) unmapped and relocated hazards per sample (as `MapSamples` holds them).
    `buffers`: the last draw's, changed in place where this one differs (the same tables as made afresh)."""
    from companion.sampled_tables import SampledTables

    M, C = prior_in.shape[0], p.W * p.H
    b = TableBuffers() if buffers is None else buffers
    fresh = not b.holds(p, M)
    if fresh:
        b.allocate(p, M)
    seed = np.uint64(int(rng.integers(0, 2 ** 63)))
    rec = np.zeros((M, 2, C), np.int32) if record else np.zeros((0, 2, 0), np.int32)
    while True:
        n = _draw(M, p.cum_h, p.shape, p.rate, p.h, p.unseen, *relocated, seed, *b.st, rec)
        if n <= len(b.st[1]):
            break
        b.st = (b.st[0], np.empty(2 * n, np.int64), np.empty(2 * n, np.int64))
        rec[:] = 0
    prior_in = np.ascontiguousarray(prior_in, np.bool_)
    _tables(prior_in, b.prior_in, fresh, p.varies, p.pkind, p.hz_cost, *p.prior_spans, p.base_inside, p.base_view,
            *p.units, *p.stamp, p.stamp_cost, p.W, p.H, *b.st, *b.old, b.counts, *b.tables)
    b.st, b.old = b.old, b.st
    b.prior_in[:] = prior_in
    t = SampledTables(M, C, *b.tables)
    return (t, rec.reshape(M, 2, p.W, p.H)) if record else t


def warm() -> None:
    """Compile (or load from the cache) the kernels on a tiny map."""
    if not AVAILABLE:
        return
    one = np.array([[1.0, 1.0, 1.0, 0.0]])
    rates = [(np.full(8, 0.1), np.full(8, 2.0))] * 2
    for unit_of in (None, np.zeros(1, np.int64)):
        p = plan(np.zeros((0, 4)), one, np.zeros(1, bool), (3, 3), 1.0, 1.0, rates, np.arange(1, 9), unit_of)
        sampled_tables(p, np.ones((1, 1), bool), NO_RELOCATION, np.random.default_rng(0), record=True)
