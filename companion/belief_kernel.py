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

    @njit(cache=True)
    def _tables(prior_in, varies, pkind, in_xs, in_los, in_his, in_start, vw_xs, vw_los, vw_his, vw_start,
                base_inside, base_view, unit_rep, unit_inside, unit_view, seen_inside, seen_view, st_in_xs, st_in_los, st_in_his, st_vw_xs, st_vw_los, st_vw_his, k,
                cum_h, shape, rate, h, unseen, rel_m, rel_cell, rel_kind, W, H, seed,
                in_crater, in_dust, craters_fov, dust_fov, record):
        """Both kinds' tables for every sample, (M * C,) each; `record` (M, 2, C), unless empty, gets the
        unmapped and relocated hazards counted per sample, kind and cell (for the tests).

        With units (hazards kept or dropped together, unit_rep a column of each), a sample starts from the
        shared tables less its dropped units' tables, or from the seen hazards' plus its kept units', whichever
        adds fewer; without, from the shared tables less each dropped hazard's spans."""
        M, P = prior_in.shape
        C = W * H
        U = unseen.shape[0]
        keep_record = record.shape[0] > 0
        work = np.empty(C, np.int32)
        state = _mix(seed)
        r = 0
        for m in range(M):
            r0 = r
            while r < rel_m.shape[0] and rel_m[r] == m:
                r += 1
            for kind in range(2):
                inside = in_crater if kind == 0 else in_dust
                view = craters_fov if kind == 0 else dust_fov
                base = m * C
                n_units = unit_rep.shape[0]
                if n_units:
                    kept = 0
                    for g in range(n_units):
                        kept += prior_in[m, unit_rep[g]]
                    add = kept < n_units - kept
                    if add:
                        work[:] = seen_inside[kind]
                        view[base:base + C] = seen_view[kind]
                    else:
                        work[:] = base_inside[kind]
                        view[base:base + C] = base_view[kind]
                    sign = 1 if add else -1
                    for g in range(n_units):
                        if prior_in[m, unit_rep[g]] == add:
                            ui, uv = unit_inside[g, kind], unit_view[g, kind]
                            for c in range(C):
                                work[c] += sign * ui[c]
                                view[base + c] += sign * uv[c]
                else:
                    work[:] = base_inside[kind]
                    view[base:base + C] = base_view[kind]
                    for j in range(P):  # the prior hazards this sample dropped
                        if varies[j] and pkind[j] == kind and not prior_in[m, j]:
                            _add_spans(work, 0, in_xs, in_los, in_his, in_start[j], in_start[j + 1], H, -1)
                            _add_spans(view, base, vw_xs, vw_los, vw_his, vw_start[j], vw_start[j + 1], H, -1)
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
                    _stamp(work, 0, unseen[j], st_in_xs, st_in_los, st_in_his, st_in_xs.shape[0], k, W, H, n)
                    _stamp(view, base, unseen[j], st_vw_xs, st_vw_los, st_vw_his, st_vw_xs.shape[0], k, W, H, n)
                    if keep_record:
                        record[m, kind, unseen[j]] += n
                    state += _GAMMA
                    e = cum_h[kind, j] + _exp1(state)
                for t in range(r0, r):
                    if rel_kind[t] == kind:
                        _stamp(work, 0, rel_cell[t], st_in_xs, st_in_los, st_in_his, st_in_xs.shape[0], k, W, H, 1)
                        _stamp(view, base, rel_cell[t], st_vw_xs, st_vw_los, st_vw_his, st_vw_xs.shape[0], k, W, H, 1)
                        if keep_record:
                            record[m, kind, rel_cell[t]] += 1
                for c in range(C):
                    inside[base + c] = work[c] > 0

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
    units: tuple  # (a column of each unit (U,), per-unit inside counts (U, 2, C), in view (U, 2, C), the seen
    #               hazards' inside counts (2, C), in view (2, C)); no units: empty
    stamp: tuple  # an unmapped hazard's spans relative to (k, k): (in xs, los, his, view xs, los, his, k)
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
                     part.units, part.stamp, np.cumsum(h, axis=1), shape, rate, h, np.asarray(unseen, np.int64), key)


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
    units = (np.zeros(0, np.int64), np.zeros((0, 2, C), np.int32), np.zeros((0, 2, C), np.int32), seen_part[0],
             prior_part[0])
    if unit_of is not None and len(prior):
        ids, rep, unit = np.unique(np.where(dropped_always, -1, unit_of), return_index=True, return_inverse=True)
        keep = ids >= 0
        renumber = np.cumsum(keep) - 1
        unit = np.where(keep[unit], renumber[unit], -1)
        u_in, u_vw = _base(np.concatenate([np.full(S, -1, np.int64), unit]), int(keep.sum()), *s_in, *s_vw,
                           kinds, H, C)
        units = (rep[keep].astype(np.int64), u_in, u_vw, seen_part[0], prior_part[0])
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
    return TablePlan(W, H, prior[:, 3].astype(np.int64), ~dropped_always, tuple(prior_spans), base_inside, base_view,
                     units, stamp, None, None, None, None, None)


NO_RELOCATION = (np.zeros(0, np.int64),) * 3


def sampled_tables(p: TablePlan, prior_in: np.ndarray, relocated, rng: np.random.Generator, record: bool = False):
    """The `SampledTables` of M samples: prior_in (M, P) the prior hazards each keeps, `relocated` (sample, cell,
    kind) arrays of the moved hazards in sample order, one draw of `rng` for the unmapped hazards' stream.
    With `record`, also the (M, 2, W, H) unmapped and relocated hazards per sample (as `MapSamples` holds them)."""
    from companion.sampled_tables import SampledTables

    M, C = prior_in.shape[0], p.W * p.H
    out = [np.empty(M * C, np.bool_), np.empty(M * C, np.bool_), np.empty(M * C, np.int32), np.empty(M * C, np.int32)]
    rec = np.zeros((M, 2, C), np.int32) if record else np.zeros((0, 2, 0), np.int32)
    _tables(np.ascontiguousarray(prior_in), p.varies, p.pkind, *p.prior_spans, p.base_inside, p.base_view, *p.units,
            *p.stamp,
            p.cum_h, p.shape, p.rate, p.h, p.unseen, *relocated, p.W, p.H, np.uint64(int(rng.integers(0, 2 ** 63))),
            *out, rec)
    t = SampledTables(M, C, out[0], out[1], out[2], out[3])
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
