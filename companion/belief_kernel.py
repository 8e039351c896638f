"""The compiled path from the map belief to the rollouts' per-cell tables in one call, no map samples between.

`MapBelief.sample` (the numpy path) draws M maps (an (M, P) keep mask and dense (M, W, H) unmapped
counts per kind), then `SampledTables.build` convolves every sample's hazards afresh; stamping those
samples' tables in a compiled loop was still most of a 25-rollout assessment. Here what does not change between assessments of one belief version is
worked out once (`TablePlan`): the tables of the seen hazards plus every prior hazard a sample can
keep, each prior hazard's row spans, the stamp of an unmapped hazard, and the cumulative hazard of
the unseen cells. A sample's tables are those shared ones less the prior hazards (or units of them)
the sample dropped, plus its unmapped and relocated hazards.

What is written, and when. The rollouts read only whether a cell is inside a crater or dust; those
tables are kept between draws (`TableBuffers`) and changed where the new draw differs from the last
(the units kept in one and not the other, the last draw's hazards out, this one's in): a few dozen
cells a sample rather than all of them. The counts in view are read only along the chosen goal's
rollouts, for the experience buffer: with few rollouts they are worked out at the cells those
rollouts visit (`DrawnTables.samples`), with many every sample's tables are made whole first. The
same integers whichever way (tests/companion/test_belief_kernel.py).

Unmapped hazards, drawn sparsely. Per unseen cell j the count is Poisson(Gamma(shape_j, rate_j)),
P(0) = p0_j = (rate_j / (1 + rate_j))^shape_j, independently over cells. With h_j = -log p0_j and
H_j = h_1 + ... + h_j, P(cells 1..j all zero) = exp(-H_j), so the first non-zero cell is the first j
with H_j > E, E ~ Exp(1); after a non-zero cell at j the next is the first j' with H_j' - H_j > E',
E' ~ Exp(1) afresh (the cells are independent), and a non-zero cell's count is drawn from the
negative binomial conditioned on >= 1. The same distribution as one draw per cell (the numpy path's
gamma and Poisson), from a handful of uniforms per sample
rather than one per unseen cell (tests/companion/test_belief_kernel.py).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from companion import kernel_threads
from companion.rollout_kernel import AVAILABLE
from companion.sampled_tables import SampledTables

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
    def _kept_changes(arr, base, m, kind, rebuild, prior_in, old_in, varies, pkind, unit_rep, u_ptr, u_idx, u_val,
                      xs, los, his, start, H):
        """Into sample m's table `arr` (from `base`) of this kind: what it keeps otherwise than the table it starts
        from, the base (`rebuild`: every unit or prior hazard it drops) or the last draw's (what changed), by units'
        sparse rows (u_*) or, without units, prior hazards' row spans (xs, los, his from start[j])."""
        n_units = unit_rep.shape[0]
        for g in range(n_units):
            now = prior_in[m, unit_rep[g]]
            if (now if rebuild else now == old_in[m, unit_rep[g]]):
                continue
            d = 1 if now else -1
            q = g * 2 + kind
            for e in range(u_ptr[q], u_ptr[q + 1]):
                arr[base + u_idx[e]] += d * u_val[e]
        for j in range(prior_in.shape[1] if n_units == 0 else 0):
            if not varies[j] or pkind[j] != kind:
                continue
            now = prior_in[m, j]
            if (now if rebuild else now == old_in[m, j]):
                continue
            _add_spans(arr, base, xs, los, his, start[j], start[j + 1], H, 1 if now else -1)

    @njit(cache=True, inline="always")
    def _span_ends(ends, cell, d, xs, los, his, n_spans, k, W, H):
        """`_stamp`'s spans as +d at their first cell and -d past their last, rows H + 1 long (clipped alike)."""
        x, y = cell // H, cell % H
        for s in range(n_spans):
            cx = x + xs[s] - k
            if 0 <= cx < W:
                lo, hi = max(y + los[s] - k, 0), min(y + his[s] - k, H - 1)
                if lo <= hi:
                    ends[cx * (H + 1) + lo] += d
                    ends[cx * (H + 1) + hi + 1] -= d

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
    def _tables_of(m, prior_in, old_in, fresh, varies, pkind, hz_cost, in_xs, in_los, in_his, in_start, base_inside,
                   unit_rep, ui_ptr, ui_idx, ui_val, st_in_xs, st_in_los, st_in_his, k, stamp_cost, W, H,
                   st_start, st_cell, st_n, old_start, old_cell, old_n, counts, in_crater, in_dust):
        """`_tables` for sample m alone: it writes only sample m's slices of counts and the inside tables."""
        P = prior_in.shape[1]
        C = W * H
        n_units = unit_rep.shape[0]
        n_in = st_in_xs.shape[0]
        for kind in range(2):
            inside = in_crater if kind == 0 else in_dust
            slot = m * 2 + kind
            vbase, cbase = m * C, slot * C
            rebuild = fresh
            if not rebuild:  # the cells a change would touch, against a new copy's
                cost = (old_start[slot + 1] - old_start[slot] + st_start[slot + 1] - st_start[slot]) * stamp_cost
                for g in range(n_units):
                    if prior_in[m, unit_rep[g]] != old_in[m, unit_rep[g]]:
                        cost += ui_ptr[g * 2 + kind + 1] - ui_ptr[g * 2 + kind]
                for j in range(P if n_units == 0 else 0):
                    if varies[j] and pkind[j] == kind and prior_in[m, j] != old_in[m, j]:
                        cost += hz_cost[j]
                rebuild = 2 * cost > C
            if rebuild:
                counts[cbase:cbase + C] = base_inside[kind]
            else:
                for t in range(old_start[slot], old_start[slot + 1]):  # the last draw's hazards out
                    _stamp(counts, cbase, old_cell[t], st_in_xs, st_in_los, st_in_his, n_in, k, W, H, -old_n[t])
            # what this sample keeps otherwise than the tables it starts from (the base keeps everything)
            _kept_changes(counts, cbase, m, kind, rebuild, prior_in, old_in, varies, pkind, unit_rep, ui_ptr, ui_idx,
                          ui_val, in_xs, in_los, in_his, in_start, H)
            for t in range(st_start[slot], st_start[slot + 1]):  # this draw's hazards in
                _stamp(counts, cbase, st_cell[t], st_in_xs, st_in_los, st_in_his, n_in, k, W, H, st_n[t])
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

    @njit(cache=True, nogil=True)
    def _tables(prior_in, old_in, fresh, varies, pkind, hz_cost, in_xs, in_los, in_his, in_start, base_inside,
                unit_rep, ui_ptr, ui_idx, ui_val, st_in_xs, st_in_los, st_in_his, k, stamp_cost, W, H,
                st_start, st_cell, st_n, old_start, old_cell, old_n, counts, in_crater, in_dust, part, parts):
        """Both kinds' inside tables of every sample, (M * C,) each, and the counts they come from `counts`
        (M * 2 * C,): from the units (without units, the prior hazards) sample m keeps, prior_in, and the
        hazards drawn for it (`_draw`'s st_*).

        A sample's tables are either made from the shared ones (the plan's base: the seen hazards and every
        prior hazard a sample can keep) less what it dropped plus what was drawn for it, or, unless `fresh`,
        changed from the last draw's the arrays still hold (old_in, old_*): the units kept in one draw and not
        the other, the last draw's hazards out and this one's in, so only the cells those touch are written.
        The same integers either way; the second wherever it touches fewer cells. Samples part, part + parts, ...
        (`companion.kernel_threads.spread`): each writes only its own slices."""
        for m in range(part, prior_in.shape[0], parts):
            _tables_of(m, prior_in, old_in, fresh, varies, pkind, hz_cost, in_xs, in_los, in_his, in_start,
                       base_inside, unit_rep, ui_ptr, ui_idx, ui_val, st_in_xs, st_in_los, st_in_his, k, stamp_cost,
                       W, H, st_start, st_cell, st_n, old_start, old_cell, old_n, counts, in_crater, in_dust)

    @njit(cache=True)
    def _views_of(m, stamp_cost, prior_in, old_in, fresh, varies, pkind, vw_xs, vw_los, vw_his, vw_start, base_view,
                  unit_rep, uv_ptr, uv_idx, uv_val, st_vw_xs, st_vw_los, st_vw_his, k, W, H, st_start, st_cell, st_n,
                  old_start, old_cell, old_n, craters_fov, dust_fov):
        """`_views` for sample m alone (stamp_cost: the cells one drawn hazard's stamp writes)."""
        P = prior_in.shape[1]
        C = W * H
        n_units = unit_rep.shape[0]
        n_vw = st_vw_xs.shape[0]
        scratch = np.empty(W * (H + 1), np.int64)
        for kind in range(2):
            view = craters_fov if kind == 0 else dust_fov
            slot, base = m * 2 + kind, m * C
            rebuild = fresh
            if not rebuild:
                cost = (old_start[slot + 1] - old_start[slot] + st_start[slot + 1] - st_start[slot]) * stamp_cost
                for g in range(n_units):
                    if prior_in[m, unit_rep[g]] != old_in[m, unit_rep[g]]:
                        cost += uv_ptr[g * 2 + kind + 1] - uv_ptr[g * 2 + kind]
                for j in range(P if n_units == 0 else 0):
                    if varies[j] and pkind[j] == kind and prior_in[m, j] != old_in[m, j]:
                        cost += 2 * (vw_start[j + 1] - vw_start[j]) * k
                rebuild = cost > C
            if rebuild:
                view[base:base + C] = base_view[kind]
            _kept_changes(view, base, m, kind, rebuild, prior_in, old_in, varies, pkind, unit_rep, uv_ptr, uv_idx,
                          uv_val, vw_xs, vw_los, vw_his, vw_start, H)
            # the last draw's hazards out (unless rebuilt), this one's in: a stamp at a time, or, when they write
            # more than twice the grid (a map out of date relocates most chart hazards in every sample), each
            # stamp's row spans as their two ends, summed along each row once: the same integers, 2 (2k + 1)
            # writes a stamp instead of its (2k + 1)^2 cells
            o0, o1 = old_start[slot], old_start[slot] if rebuild else old_start[slot + 1]
            i0, i1 = st_start[slot], st_start[slot + 1]
            if (o1 - o0 + i1 - i0) * stamp_cost > 2 * C:
                scratch[:] = 0
                for t in range(o0, o1):
                    _span_ends(scratch, old_cell[t], -old_n[t], st_vw_xs, st_vw_los, st_vw_his, n_vw, k, W, H)
                for t in range(i0, i1):
                    _span_ends(scratch, st_cell[t], st_n[t], st_vw_xs, st_vw_los, st_vw_his, n_vw, k, W, H)
                for cx in range(W):
                    acc = 0
                    row, srow = base + cx * H, cx * (H + 1)
                    for yy in range(H):
                        acc += scratch[srow + yy]
                        view[row + yy] += acc
            else:
                for t in range(o0, o1):
                    _stamp(view, base, old_cell[t], st_vw_xs, st_vw_los, st_vw_his, n_vw, k, W, H, -old_n[t])
                for t in range(i0, i1):
                    _stamp(view, base, st_cell[t], st_vw_xs, st_vw_los, st_vw_his, n_vw, k, W, H, st_n[t])

    @njit(cache=True, nogil=True)
    def _views(prior_in, old_in, fresh, varies, pkind, vw_xs, vw_los, vw_his, vw_start, base_view, unit_rep, uv_ptr,
               uv_idx, uv_val, st_vw_xs, st_vw_los, st_vw_his, k, W, H, st_start, st_cell, st_n, old_start, old_cell,
               old_n, craters_fov, dust_fov, part, parts):
        """Both kinds' counts in view of every sample, (M * C,) each, whole: the shared ones less what the sample
        dropped, plus its drawn hazards' stamps; unless `fresh`, changed from the draw they were last made for
        (old_in, old_*) as `_tables` changes the inside tables, wherever that writes fewer cells. Samples part,
        part + parts, ... as `_tables`."""
        stamp_cost = _stamp_cells(st_vw_los, st_vw_his)
        for m in range(part, prior_in.shape[0], parts):
            _views_of(m, stamp_cost, prior_in, old_in, fresh, varies, pkind, vw_xs, vw_los, vw_his, vw_start,
                      base_view, unit_rep, uv_ptr, uv_idx, uv_val, st_vw_xs, st_vw_los, st_vw_his, k, W, H, st_start,
                      st_cell, st_n, old_start, old_cell, old_n, craters_fov, dust_fov)

    @njit(cache=True, inline="always")
    def _stamp_cells(los, his):
        """The cells a stamp of these row spans writes."""
        n = 0
        for s in range(los.shape[0]):
            n += his[s] - los[s] + 1
        return n

    @njit(cache=True)
    def _gather(path, col0, n, map_off, base_view, prior_in, varies, pkind, unit_rep, unit_view, hazard_view,
                st_start, st_cell, st_n, mask, k, cell_x, cell_y, W, H, reach_step, final_hits, done_step, breaking,
                steps, k0, k1, craters, dust, alive):
        """Rows k0..k1 - 1 of `experience.samples` of rollouts col0..col0 + n - 1, into craters, dust, alive
        (k1 - k0, n), with the counts in view worked out at the cells they visit, from what `_views` would have
        made there: the shared count, less the dropped units' (unit_view (U, 2, C)) or hazards' (hazard_view
        (P, C)), plus the drawn hazards whose view stamp (mask) covers it."""
        C = W * H
        M, P = prior_in.shape
        n_units = unit_rep.shape[0]
        w = 2 * k + 1
        # per rollout: its sample, its last step seen, the units (or hazards) its sample dropped
        m_of, last = np.empty(n, np.int64), np.empty(n, np.int64)
        d_start = np.zeros(n + 1, np.int64)
        dropped = np.empty(n * max(n_units, P), np.int64)
        nd = 0
        for c in range(n):
            i = col0 + c
            m = map_off[i] // C if map_off.shape[0] else 0
            m_of[c] = m
            ended = reach_step[i] <= steps or final_hits[i] >= breaking
            last[c] = done_step[i] - (1 if ended else 0)
            if n_units:
                for g in range(n_units):
                    if not prior_in[m, unit_rep[g]]:
                        dropped[nd] = g
                        nd += 1
            else:
                for j in range(P):
                    if varies[j] and not prior_in[m, j]:
                        dropped[nd] = j
                        nd += 1
            d_start[c + 1] = nd
        prev = np.full(n, -1, np.int64)
        vc, vd = np.zeros(n, np.int64), np.zeros(n, np.int64)
        for kk in range(k0, k1):  # step by step, the rollouts side by side: each output row written in one run
            for c in range(n):
                cell = path[col0 + c, kk]
                if cell != prev[c]:  # a rollout that ended stays on its cell, so past its end this is skipped
                    prev[c] = cell
                    x, y = cell_x[cell], cell_y[cell]  # looked up: a 64-bit division costs more than the rest
                    m = m_of[c]
                    for kind in range(2):
                        v = base_view[kind, cell]
                        for e in range(d_start[c], d_start[c + 1]):
                            if n_units:
                                v -= unit_view[dropped[e], kind, cell]
                            elif pkind[dropped[e]] == kind:
                                v -= hazard_view[dropped[e], cell]
                        slot = m * 2 + kind
                        for t in range(st_start[slot], st_start[slot + 1]):
                            dx = x - cell_x[st_cell[t]] + k
                            dy = y - cell_y[st_cell[t]] + k
                            if 0 <= dx < w and 0 <= dy < w and mask[dx, dy]:
                                v += st_n[t]
                        if kind == 0:
                            vc[c] = v
                        else:
                            vd[c] = v
                craters[kk - k0, c] = vc[c]
                dust[kk - k0, c] = vd[c]
                alive[kk - k0, c] = kk + 1 <= last[c]

    @njit(cache=True)
    def _rates(n, v, cells, c0, c1, beta0, kappa, share0, share1, shape, rate, h, cum_h):
        """`MapBelief.rate`'s (shape, rate) at the unseen cells for both kinds, -log P(no unmapped hazard) and its
        running sum: the same operations in the same order as its numpy (A = 2 alpha0 + n + kappa g, then
        pi_k A; B = beta0 + v + kappa; shape log1p(1 / B); a running sum), so the same doubles."""
        run0, run1 = 0.0, 0.0
        for j in range(cells.shape[0]):
            c = cells[j]
            pooled = c0 + n[c] + c1
            r = beta0 + v[c] + kappa
            lg = np.log1p(1.0 / r)
            s0, s1 = share0 * pooled, share1 * pooled
            shape[0, j], shape[1, j] = s0, s1
            rate[0, j], rate[1, j] = r, r
            h0, h1 = s0 * lg, s1 * lg
            h[0, j], h[1, j] = h0, h1
            run0 += h0
            run1 += h1
            cum_h[0, j], cum_h[1, j] = run0, run1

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

    @njit(cache=True)
    def _sparse_rows(rows):
        """`_sparse` of (R, C) int32 rows: the pointers, then the cells and counts of the non-zero entries in row order."""
        R, C = rows.shape
        ptr = np.zeros(R + 1, np.int64)
        for r in range(R):
            n = 0
            for c in range(C):
                if rows[r, c] != 0:
                    n += 1
            ptr[r + 1] = ptr[r] + n
        cells, counts = np.empty(ptr[R], np.int64), np.empty(ptr[R], np.int32)
        e = 0
        for r in range(R):
            for c in range(C):
                if rows[r, c] != 0:
                    cells[e], counts[e] = c, rows[r, c]
                    e += 1
        return ptr, cells, counts

    @njit(cache=True)
    def _hazard_views(vw_xs, vw_los, vw_his, vw_start, H, C):
        """(P, C) whether each prior hazard is in view from each cell."""
        P = vw_start.shape[0] - 1
        out = np.zeros((P, C), np.bool_)
        for j in range(P):
            for s in range(vw_start[j], vw_start[j + 1]):
                for y in range(vw_los[s], vw_his[s] + 1):
                    out[j, vw_xs[s] * H + y] = True
        return out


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
    unit_view: np.ndarray  # (U, 2, C) int32 each unit's counts in view (for looking cells up)
    hazard_view: np.ndarray  # without units: (P, C) bool whether each prior hazard is in view from the cell
    hz_cost: np.ndarray  # (P,) cells inside a prior hazard
    stamp: tuple  # an unmapped hazard's spans relative to (k, k): (in xs, los, his, view xs, los, his, k)
    stamp_cost: int  # cells inside its stamp
    view_mask: np.ndarray  # (2k + 1, 2k + 1) bool: its view stamp
    cell_x: np.ndarray  # (C,) each cell's x
    cell_y: np.ndarray  # (C,) and y
    cum_h: np.ndarray  # (2, U) cumulative -log P(no unmapped hazard) over the unseen cells
    shape: np.ndarray  # (2, U) Gamma shapes
    rate: np.ndarray  # (2, U) Gamma rates
    h: np.ndarray  # (2, U) -log P(no unmapped hazard) per cell (P(none) itself is needed only where one is drawn)
    unseen: np.ndarray  # (U,) cells
    hazards_key: tuple = ()  # what the hazard part (all above but the rates) was made from


def rate_tables(n: np.ndarray, v: np.ndarray, cells: np.ndarray, alpha0: float, beta0: float, kappa: float, g: float,
                shares) -> tuple:
    """(shape, rate, h, cum_h), each (2, U), of the map belief's rates at the flat unseen `cells`, from the counts
    near each cell n, v (flat), the prior (alpha0, beta0), the view's weight kappa and rate g, the kinds' shares
    (`MapBelief.rate`'s formula: tests/companion/test_belief_kernel.py checks the two give the same doubles)."""
    U = len(cells)
    out = tuple(np.empty((2, U)) for _ in range(4))
    _rates(np.ascontiguousarray(n, np.float64), np.ascontiguousarray(v, np.float64), np.asarray(cells, np.int64),
           2.0 * float(alpha0), float(kappa) * float(g), float(beta0), float(kappa), float(shares[0]),
           float(shares[1]), *out)
    return out


def plan(seen: np.ndarray, prior: np.ndarray, dropped_always: np.ndarray, size, unmapped_r: float, fov: float,
         rates, unseen: np.ndarray, unit_of: np.ndarray | None = None, previous: TablePlan | None = None) -> TablePlan:
    """The shared part of one belief version's tables: hazards (K, 4), `dropped_always` (P,) prior hazards no
    sample keeps, `rates` per kind (shape, rate) over the unseen cells, or `rate_tables`' four arrays, `unit_of`
    (P,) which unit of hazards kept or dropped together each prior hazard is in (None: each on its own). The
    hazard part is taken from `previous` when made from the same hazards: most steps only view new cells, which
    changes the rates alone."""
    key = (seen.tobytes(), prior.tobytes(), dropped_always.tobytes(), None if unit_of is None else unit_of.tobytes(),
           tuple(size), float(unmapped_r), float(fov))
    if previous is not None and previous.hazards_key == key:
        part = previous
    else:
        part = _hazard_part(seen, prior, dropped_always, size, unmapped_r, fov, unit_of)
    if len(rates) == 4:
        shape, rate, h, cum_h = rates
    else:
        shape = np.ascontiguousarray(np.stack([r[0] for r in rates]), float).reshape(2, -1)
        rate = np.ascontiguousarray(np.stack([r[1] for r in rates]), float).reshape(2, -1)
        h = shape * np.log1p(1.0 / rate)  # -log p0
        cum_h = np.cumsum(h, axis=1)
    return TablePlan(part.W, part.H, part.pkind, part.varies, part.prior_spans, part.base_inside, part.base_view,
                     part.units, part.unit_view, part.hazard_view, part.hz_cost, part.stamp, part.stamp_cost,
                     part.view_mask, part.cell_x, part.cell_y, cum_h, shape, rate, h, np.asarray(unseen, np.int64),
                     key)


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
    base_inside, base_view = seen_part.sum(axis=0, dtype=np.int32), prior_part.sum(axis=0, dtype=np.int32)
    none = np.zeros((0, 2, C), np.int32)
    units, unit_view = (np.zeros(0, np.int64),) + _sparse(none) + _sparse(none), none
    if unit_of is not None and len(prior):
        ids, rep, unit = np.unique(np.where(dropped_always, -1, unit_of), return_index=True, return_inverse=True)
        keep = ids >= 0
        renumber = np.cumsum(keep) - 1
        unit = np.where(keep[unit], renumber[unit], -1)
        u_in, unit_view = _base(np.concatenate([np.full(S, -1, np.int64), unit]), int(keep.sum()), *s_in, *s_vw,
                                kinds, H, C)
        units = (rep[keep].astype(np.int64),) + _sparse(u_in) + _sparse(unit_view)
    # the prior rows' spans, renumbered from 0
    prior_spans = []
    for xs, los, his, start in (s_in, s_vw):
        b = start[S]
        prior_spans.extend([xs[b:start[-1]], los[b:start[-1]], his[b:start[-1]], start[S:] - b])
    hazard_view = np.zeros((0, C), np.bool_) if len(units[0]) else _hazard_views(*prior_spans[4:], H, C)
    _, los, his, start = prior_spans[:4]
    hz_cost = np.zeros(len(prior), np.int64)
    if len(los):
        hz_cost = np.bincount(np.repeat(np.arange(len(prior)), np.diff(start)), weights=his - los + 1,
                              minlength=len(prior)).astype(np.int64)
    stamp, stamp_cost, view_mask = _unmapped_stamp(float(unmapped_r), float(fov))
    cell_x, cell_y = _cell_xy(W, H)
    return TablePlan(W, H, prior[:, 3].astype(np.int64), ~dropped_always, tuple(prior_spans), base_inside, base_view,
                     units, unit_view, hazard_view, hz_cost, stamp, stamp_cost, view_mask, cell_x, cell_y,
                     None, None, None, None, None)


# A mission has one grid and one unmapped-hazard radius: what depends on those alone is made once, and shared by
# every plan (the kernels only read it).
_STAMPS: dict = {}
_CELL_XY: dict = {}


def _unmapped_stamp(unmapped_r: float, fov: float) -> tuple:
    """(the stamp's spans relative to (k, k): in xs, los, his, view xs, los, his, k; cells inside it; its view mask)."""
    key = (unmapped_r, fov)
    if key not in _STAMPS:
        k = int(np.ceil(unmapped_r + fov)) + 1
        centre = np.array([[float(k), float(k), unmapped_r, 0.0]])
        st_in = _all_spans(centre, 0.0, True, 2 * k + 1, 2 * k + 1)
        st_vw = _all_spans(centre, fov, False, 2 * k + 1, 2 * k + 1)
        stamp = tuple(a[:st[3][1]] for st in (st_in, st_vw) for a in st[:3]) + (k,)
        view_mask = np.zeros((2 * k + 1, 2 * k + 1), np.bool_)
        for x, lo, hi in zip(*stamp[3:6]):
            view_mask[x, lo:hi + 1] = True
        if len(_STAMPS) > 64:
            _STAMPS.clear()
        _STAMPS[key] = stamp, int((stamp[2] - stamp[1] + 1).sum()), view_mask
    return _STAMPS[key]


def _cell_xy(W: int, H: int) -> tuple:
    if (W, H) not in _CELL_XY:
        if len(_CELL_XY) > 64:
            _CELL_XY.clear()
        c = np.arange(W * H, dtype=np.int64)
        _CELL_XY[W, H] = c // H, c % H
    return _CELL_XY[W, H]


def _sparse(dense: np.ndarray) -> tuple:
    """(U, 2, C) counts as (pointers (2U + 1,), cells, counts) of their non-zero entries, slot u * 2 + kind."""
    rows = np.ascontiguousarray(dense.reshape(-1, dense.shape[-1]), np.int32)
    return _sparse_rows(rows)  # compiled: numpy's mask, nonzero and gather were half of a new hazard part


NO_RELOCATION = (np.zeros(0, np.int64),) * 3
# rollouts up to which the experience rows look their counts up along the rollouts (a step in flight makes a
# chunk of them: 16 x 64 lookups, some tens of us); more, and the counts in view are made whole at the assessment
LOOKUP_ROLLOUTS = 64
# cells a draw's stamps write (drawn hazards in and out, times a stamp's cells) from which the samples' tables are
# spread over the threads: a map known out of date relocates most of its ~60 chart hazards in every sample, some
# 2,300 stamps at 25 samples, 1 ms of view stamps on one thread; the few unmapped hazards of a fresh map stay on one
SPREAD_MIN_CELLS = 20_000


def _spread(cells: int) -> bool:
    """Whether stamping this many cells is worth the kernel's threads (and a core is free for them)."""
    from companion import rollout_kernel

    return cells >= SPREAD_MIN_CELLS and rollout_kernel.threads() > 1 and (
        not rollout_kernel.LOAD_AWARE or rollout_kernel._core_to_spare())


class TableBuffers:
    """One belief's last draw of inside tables, kept so that the next draw writes only the cells where it
    differs (`_tables`): at 25 rollouts copying every sample's tables whole was a third of an assessment."""

    def __init__(self):
        self.base = None  # the plan's base_inside the arrays were made against (a new hazard part: made afresh)
        self.M = -1
        self.draws = 0  # how many draws the arrays have held: a `DrawnTables` reads only its own

    def holds(self, p: TablePlan, M: int) -> bool:
        return self.base is p.base_inside and self.M == M

    def allocate(self, p: TablePlan, M: int) -> None:
        C = p.W * p.H
        self.base, self.M = p.base_inside, M
        self.inside = (np.empty(M * C, np.bool_), np.empty(M * C, np.bool_))
        self.counts = np.empty(M * 2 * C, np.int32)
        # the counts in view, made whole only when asked for (`DrawnTables._made`), of the draw `views_of` holds
        self.views, self.views_in = None, None
        self.views_of = (np.zeros(2 * M + 1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64))
        self.prior_in = np.zeros((M, len(p.varies)), np.bool_)
        cap = max(64, 8 * M)
        self.st = (np.zeros(2 * M + 1, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64))
        self.old = (np.zeros(2 * M + 1, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64))


class DrawnTables(SampledTables):
    """The `SampledTables` of one draw from the belief: the inside tables are `TableBuffers`' arrays (valid until
    the next draw into them), the counts in view are made on first read, or looked up along the rollouts that
    need them (`samples`), which at 25 rollouts reads a few hundred cells rather than making 25 x C."""

    def __init__(self, p: TablePlan, buffers: TableBuffers, spread: bool | None = None):
        self.n_maps, self.n_cells = buffers.M, p.W * p.H
        self.in_crater, self.in_dust = buffers.inside
        self.plan, self.buffers, self.draw = p, buffers, buffers.draws
        self.spread = spread  # the views over the threads (None: as their stamps' cells say)
        self._views = None

    def _check(self) -> TableBuffers:
        if self.buffers.draws != self.draw:
            raise RuntimeError("belief_kernel.DrawnTables: the buffers hold a later draw than these tables")
        return self.buffers

    def _made(self):
        b = self._check()  # the view arrays are the buffers' too: only this draw's may read them
        if self._views is None:
            p = self.plan
            fresh = b.views is None
            if fresh:
                M, C = self.n_maps, self.n_cells
                b.views = (np.empty(M * C, np.int32), np.empty(M * C, np.int32))
                b.views_in = np.zeros_like(b.prior_in)
            spread = self.spread
            if spread is None:  # the stamps out (the draw the views hold) and in (this one), each its view stamp
                spread = _spread(int(b.old[0][-1] + b.views_of[0][-1]) * int(p.view_mask.sum()))
            kernel_threads.spread(
                _views, b.prior_in, b.views_in, fresh, p.varies, p.pkind, *p.prior_spans[4:], p.base_view, p.units[0],
                *p.units[4:], *p.stamp[3:], p.W, p.H, *b.old, *b.views_of, *b.views, parts=None if spread else 1)
            b.views_in[:] = b.prior_in
            b.views_of = tuple(a.copy() for a in b.old)  # the hazards the views now hold (`old` is reused)
            self._views = b.views
        return self._views

    @property
    def craters_fov(self) -> np.ndarray:
        return self._made()[0]

    @property
    def dust_fov(self) -> np.ndarray:
        return self._made()[1]

    def samples(self, ro, j: int, steps: int, breaking_hits: int):
        """`experience.samples` on these tables (`rows`, every row at once)."""
        return self.rows(ro, j, steps, breaking_hits, keep=False).whole()

    def rows(self, ro, j: int, steps: int, breaking_hits: int, keep: bool = True):
        """`experience.ExperienceRows` on these tables: the counts in view looked up at the cells the rollouts
        visit while they are fewer than half the cells `_views` would write and few enough per row that the
        steps making the rows stay short, else from the tables made whole (at the assessment).
        `keep`: of copies of what the buffers hold, for rows read after the next draw."""
        from companion import experience

        n = ro.n
        path = ro.path.T
        if self._views is not None or n * steps > self.n_maps * self.n_cells // 2 or n > LOOKUP_ROLLOUTS \
                or not path.flags.c_contiguous:
            return experience.rows_of_tables(ro, j, self.craters_fov, self.dust_fov, steps, breaking_hits, keep)
        b, p = self._check(), self.plan
        prior_in, drawn = b.prior_in, b.old
        if keep:  # small: (M, P) flags and the drawn hazards
            t = drawn[0][-1]
            prior_in, drawn = prior_in.copy(), (drawn[0].copy(), drawn[1][:t].copy(), drawn[2][:t].copy())
        args = (path, j * n, n, ro.map_offset, p.base_view, prior_in, p.varies, p.pkind, p.units[0], p.unit_view,
                p.hazard_view, *drawn, p.view_mask, p.stamp[6], p.cell_x, p.cell_y, p.W, p.H, ro.reach_step,
                ro.final_hits, ro.done_step, int(breaking_hits), int(steps))
        return experience.ExperienceRows(n, int(steps), lambda k0, k1, c, d, a: _gather(*args, k0, k1, c, d, a))


def sampled_tables(p: TablePlan, prior_in: np.ndarray, relocated, rng: np.random.Generator, record: bool = False,
                   buffers: TableBuffers | None = None, spread: bool | None = None):
    """The `DrawnTables` of M samples: prior_in (M, P) the prior hazards each keeps, `relocated` (sample, cell,
    kind) arrays of the moved hazards in sample order, one draw of `rng` for the unmapped hazards' stream.
    With `record`, also the (M, 2, W, H) unmapped and relocated hazards per sample (as `MapSamples` holds them).
    `buffers`: the last draw's, changed in place where this one differs (the same tables as made afresh).
    `spread`: the samples' tables over the kernel's threads (None: when the stamps are many, `_spread`); the same
    integers either way, each sample's written by one thread."""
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
    # the last draw's hazards out and this one's in (the views decide for themselves, `DrawnTables._made`)
    spread_tables = _spread(int(b.st[0][-1] + b.old[0][-1]) * p.stamp_cost) if spread is None else spread
    kernel_threads.spread(
        _tables, prior_in, b.prior_in, fresh, p.varies, p.pkind, p.hz_cost, *p.prior_spans[:4], p.base_inside,
        *p.units[:4], *p.stamp[:3], p.stamp[6], p.stamp_cost, p.W, p.H, *b.st, *b.old, b.counts, *b.inside,
        parts=None if spread_tables else 1)
    b.st, b.old = b.old, b.st  # `old` now holds this draw's hazards
    b.prior_in[:] = prior_in
    b.draws += 1
    t = DrawnTables(p, b, spread)
    return (t, rec.reshape(M, 2, p.W, p.H)) if record else t


def warm() -> None:
    """Compile (or load from the cache) the kernels on a tiny map."""
    if not AVAILABLE:
        return
    from companion.rollouts import Rollouts

    one = np.array([[1.0, 1.0, 1.0, 0.0]])
    rates = [(np.full(8, 0.1), np.full(8, 2.0))] * 2
    path = np.zeros((1, 3), np.int32)
    i64 = np.ones(1, np.int64)
    ro = Rollouts(np.zeros(1, np.int64), 1, path.T, np.zeros(1, bool), i64, i64, i64, np.zeros(1, np.int32))
    rate_tables(np.zeros(9), np.zeros(9), np.arange(1, 9), 0.1, 2.0, 1.0, 0.0, (0.5, 0.5))
    for unit_of, spread in itertools.product((None, np.zeros(1, np.int64)), (False, True)):
        p = plan(np.zeros((0, 4)), one, np.zeros(1, bool), (3, 3), 1.0, 1.0, rates, np.arange(1, 9), unit_of)
        buffers = TableBuffers()
        for _ in range(2):
            t, _ = sampled_tables(p, np.ones((1, 1), bool), NO_RELOCATION, np.random.default_rng(0), record=True,
                                  buffers=buffers, spread=spread)
            t.samples(ro, 0, 3, 5)
        t.craters_fov
