"""The compiled pieces of the map belief's samples: hazards' row spans, and where missing groups move.

Spans. A hazard's cells, row by row, are found with the very predicate `MapTables` uses,
sqrt((x - hx)^2 + (y - hy)^2) < r (inside) or <= r + fov (in view), so tables stamped from them
(`companion.belief_kernel`) are identical to the numpy path's, whatever the hazard's centre or radius.

Relocation. `MapBelief._relocate` moves each sample's missing a-priori groups elsewhere, a Python
loop over samples and groups; `relocated` here is that loop compiled, with the same rule (a group,
or with `unit_of` the groups the map holds by one anchor as one unit, moves with probability p_move (on
its own draw, or with `together` one draw per sample for all of them), picks a placement component by
the prior's weights, lands its centroid on an unseen cell drawn from that component (cumulative sums,
or uniform), a large group (a unit with one) placed near the goals by a goal no other large group
holds, hazards landing on seen cells dropped)
and its own SplitMix64 stream: the same distribution, other draws
(tests/companion/test_relocation_kernel.py).
"""
from __future__ import annotations

import numpy as np

from mission_specs.model.hazards import CRATER, DUST

from companion.rollout_kernel import AVAILABLE

if AVAILABLE:
    from numba import njit

    from companion.rollout_kernel import _GAMMA, _mix  # one SplitMix64 for both kernels
    from companion.watch_kernel import _pairwise  # numpy's summation order

    _F53 = 1.0 / 9007199254740992.0

    @njit(cache=True, inline="always")
    def _within(dx2, dy, R, strict):
        d = np.sqrt(dx2 + dy * dy)
        return d < R if strict else d <= R

    @njit(cache=True)
    def _spans(hx, hy, R, strict, W, H, xs, los, his):
        """The row spans of the cells with distance to (hx, hy) below (strict) or at most R: their count."""
        x0 = max(int(np.ceil(hx - R)) - 1, 0)
        x1 = min(int(np.floor(hx + R)) + 1, W - 1)
        n = 0
        for x in range(x0, x1 + 1):
            dx = x - hx
            dx2 = dx * dx
            rem = R * R - dx2
            s = np.sqrt(rem) if rem > 0.0 else 0.0
            lo, hi = int(np.ceil(hy - s)), int(np.floor(hy + s))
            # the square root above only guesses the ends; the predicate itself decides them
            while _within(dx2, (lo - 1) - hy, R, strict):
                lo -= 1
            while lo <= hi and not _within(dx2, lo - hy, R, strict):
                lo += 1
            while lo <= hi and _within(dx2, (hi + 1) - hy, R, strict):
                hi += 1
            while hi >= lo and not _within(dx2, hi - hy, R, strict):
                hi -= 1
            lo, hi = max(lo, 0), min(hi, H - 1)
            if lo <= hi:
                xs[n], los[n], his[n] = x, lo, hi
                n += 1
        return n

    @njit(cache=True)
    def _all_spans(rows, extra, strict, W, H):
        """Spans of every row (hazard k: entries start[k]..start[k + 1]), radius rows[k, 2] + extra."""
        K = rows.shape[0]
        cap = W + 3
        xs, los, his = np.empty(K * cap, np.int64), np.empty(K * cap, np.int64), np.empty(K * cap, np.int64)
        start = np.zeros(K + 1, np.int64)
        for k in range(K):
            b = start[k]
            n = _spans(rows[k, 0], rows[k, 1], rows[k, 2] + extra, strict, W, H, xs[b:], los[b:], his[b:])
            start[k + 1] = b + n
        return xs, los, his, start

    @njit(cache=True, inline="always")
    def _uniform(state):
        return np.float64(_mix(state) >> np.uint64(11)) * _F53

    @njit(cache=True, inline="always")
    def _pick(cdf, u):
        """The index np.searchsorted(cdf, u * cdf[-1], side="right") gives, capped at the last."""
        x = u * cdf[cdf.shape[0] - 1]
        lo, hi = 0, cdf.shape[0]
        while lo < hi:
            mid = (lo + hi) // 2
            if cdf[mid] <= x:
                lo = mid + 1
            else:
                hi = mid
        return min(lo, cdf.shape[0] - 1)

    @njit(cache=True)
    def _relocate(miss, group, present, confirmed, origin, big, anchor_of, mass, cdf_anchor, cdf_goals, cdf_sight,
                  weights, unseen, viewed, W, H, moved, sightings, exclusive, together, unit_of, seed, out_m,
                  out_cell, out_kind):
        """miss (M, N): origin hazards missing in each sample; present (M, G): groups with a hazard the
        sample keeps; confirmed (G,): groups a view confirmed; together: one moved-or-gone draw per sample
        for all its missing groups, else one per unit; unit_of (G,): each group's unit of relocation (its
        own, or its anchor: the lost groups of a unit move as one rigid shape, a unit with a missing large
        group is placed as a large group). Lists each moved hazard as (sample, cell, kind) in out_* (room
        for M * N), in sample order; returns how many."""
        M, N = miss.shape
        G = present.shape[1]
        A = mass.shape[0]
        n_units = 0
        for g in range(G):
            n_units = max(n_units, unit_of[g] + 1)
        state = _mix(seed)
        n_out = 0
        gmiss = np.zeros(G, np.bool_)
        umiss = np.zeros(n_units, np.bool_)
        ubig = np.zeros(n_units, np.bool_)
        held = np.zeros(max(A, 1), np.bool_)
        U = unseen.shape[0]
        c_goals, c_sight = weights[0], weights[0] + weights[1]
        for m in range(M):
            n_missing = 0
            gmiss[:] = False
            for i in range(N):
                if miss[m, i]:
                    n_missing += 1
                    gmiss[group[i]] = True
            if n_missing == 0:
                continue
            p_move = moved * max(0.0, 1.0 - sightings / n_missing)
            if together:
                state += _GAMMA
                if _uniform(state) >= p_move:
                    continue  # the sample's event moved none of its missing groups
            n_held = 0
            if exclusive:
                held[:] = False
                for g in range(G):
                    if big[g] and ((present[m, g] and not gmiss[g]) or confirmed[g]) and not held[anchor_of[g]]:
                        held[anchor_of[g]] = True
                        n_held += 1
            umiss[:] = False
            ubig[:] = False
            for g in range(G):
                if gmiss[g]:
                    umiss[unit_of[g]] = True
                    if big[g]:
                        ubig[unit_of[g]] = True
            for g in range(n_units):  # ascending, as np.unique orders them
                if not umiss[g]:
                    continue
                if not together:
                    state += _GAMMA
                    if _uniform(state) >= p_move:
                        continue
                sx, sy, c = 0.0, 0.0, 0
                for i in range(N):
                    if miss[m, i] and unit_of[group[i]] == g:
                        sx += origin[i, 0]
                        sy += origin[i, 1]
                        c += 1
                state += _GAMMA
                u_c = _uniform(state)  # which component places this group
                state += _GAMMA
                u = _uniform(state)
                if u_c >= c_sight:
                    t = unseen[min(int(u * U), U - 1)]
                elif u_c >= c_goals:
                    t = unseen[_pick(cdf_sight, u)]
                elif exclusive and ubig[g]:
                    every = n_held >= A  # every goal held: any may take it
                    total = 0.0
                    for a in range(A):
                        if every or not held[a]:
                            total += mass[a]
                    x, acc, a_pick = u * total, 0.0, -1
                    for a in range(A):
                        if every or not held[a]:
                            a_pick = a
                            acc += mass[a]
                            if x < acc:
                                break
                    if not held[a_pick]:
                        held[a_pick] = True
                        n_held += 1
                    state += _GAMMA
                    t = unseen[_pick(cdf_anchor[a_pick], _uniform(state))]
                else:
                    t = unseen[_pick(cdf_goals, u)]
                shift_x, shift_y = t // H - sx / c, t % H - sy / c
                for i in range(N):
                    if miss[m, i] and unit_of[group[i]] == g:
                        x = int(np.rint(origin[i, 0] + shift_x))
                        y = int(np.rint(origin[i, 1] + shift_y))
                        if 0 <= x < W and 0 <= y < H and not viewed[x * H + y]:
                            out_m[n_out], out_cell[n_out], out_kind[n_out] = m, x * H + y, int(origin[i, 3])
                            n_out += 1
        return n_out

    @njit(cache=True)
    def _miss_present(prior_in, prior_ids, refuted, group, n_groups):
        """`_relocate`'s masks from a sample's kept prior hazards: miss (M, N) the refuted origin hazards and
        the unseen ones dropped; present (M, G) the groups of the kept ones."""
        M, P = prior_in.shape
        N = refuted.shape[0]
        miss = np.empty((M, N), np.bool_)
        present = np.zeros((M, n_groups), np.bool_)
        for m in range(M):
            miss[m, :] = refuted
            for j in range(P):
                if prior_in[m, j]:
                    present[m, group[prior_ids[j]]] = True
                else:
                    miss[m, prior_ids[j]] = True
        return miss, present


    @njit(cache=True)
    def _placement_cdfs(per_anchor, unseen, shape, rate):
        """`MapBelief._relocation_inputs`' sums over the unseen cells in numpy's order (its gather
        per_anchor[:, unseen] of several anchors is column-major, so it adds up each anchor's masses in order, and
        the anchors per cell in order, as the cumulative sums; one anchor's row it sums pairwise), so the same doubles (tests/companion/test_relocation_kernel.py): (mass (A,), cdf_goals, cdf_anchor (A, U), cdf_sight
        of the unmapped-hazard rates shape / rate (2, U) at the unseen cells, both kinds)."""
        A, U = per_anchor.shape[0], unseen.shape[0]
        sub = np.empty((A, U))
        for a in range(A):
            for j in range(U):
                sub[a, j] = per_anchor[a, unseen[j]]
        cdf_goals, cdf_sight, cdf_anchor = np.empty(U), np.empty(U), np.empty((A, U))
        run_g, run_s = 0.0, 0.0
        for j in range(U):
            col = sub[0, j] if A else 0.0
            for a in range(1, A):
                col += sub[a, j]
            run_g += col
            cdf_goals[j] = run_g
            for a in range(A):
                cdf_anchor[a, j] = (cdf_anchor[a, j - 1] if j else 0.0) + sub[a, j]
            run_s += shape[0, j] / rate[0, j] + shape[1, j] / rate[1, j]
            cdf_sight[j] = run_s
        mass = np.zeros(A)
        if A == 1:  # one row is contiguous either way, and numpy sums it pairwise
            mass[0] = 0.0 + _pairwise(sub[0], 0, U)
        elif U:  # the column-major gather's rows numpy sums in order: each row's cumulative sum, ended
            mass[:] = cdf_anchor[:, U - 1]
        return mass, cdf_goals, cdf_anchor, cdf_sight


def placement_cdfs(per_anchor: np.ndarray, unseen: np.ndarray, shape: np.ndarray, rate: np.ndarray) -> tuple:
    """`_placement_cdfs`: per_anchor (A, C) each anchor's placement mass per cell, unseen (U,) flat cells,
    shape and rate (2, U) the unmapped-hazard rates' Gammas there."""
    return _placement_cdfs(np.ascontiguousarray(per_anchor, np.float64), np.ascontiguousarray(unseen, np.int64),
                           np.ascontiguousarray(shape, np.float64), np.ascontiguousarray(rate, np.float64))


def scatter(relocated_hazards, unmapped: dict) -> None:
    """Add `relocated`'s (sample, cell, kind) hazards to the (M, W, H) counts per kind, in place."""
    m, cell, kind = relocated_hazards
    for k in (CRATER, DUST):
        sel = kind == k
        np.add.at(unmapped[k].reshape(len(unmapped[k]), -1), (m[sel], cell[sel]), 1)


def miss_present(prior_in, prior_ids, refuted, group, n_groups: int):
    """(miss (M, N), present (M, G)): the origin hazards each sample misses (refuted, or unseen and dropped),
    and the groups with a prior hazard it keeps."""
    return _miss_present(np.ascontiguousarray(prior_in), np.ascontiguousarray(prior_ids, np.int64),
                         np.ascontiguousarray(refuted), np.ascontiguousarray(group, np.int64), int(n_groups))


def relocated(miss, group, present, confirmed, origin, big, anchor_of, mass, cdf_anchor, cdf_goals, cdf_sight,
              weights, unseen, viewed, size, moved: float, sightings: float, exclusive: bool, together: bool,
              unit_of, rng):
    """`MapBelief._relocate`'s loop on the compiled path (arguments as it works them out): the hazards it moves,
    as (sample, cell, kind) arrays in sample order."""
    W, H = size
    cap = miss.shape[0] * miss.shape[1]
    out_m, out_cell, out_kind = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64)
    n = _relocate(np.ascontiguousarray(miss), np.ascontiguousarray(group, np.int64), np.ascontiguousarray(present),
              np.ascontiguousarray(confirmed), np.ascontiguousarray(origin, float), np.ascontiguousarray(big),
              np.ascontiguousarray(anchor_of, np.int64), np.ascontiguousarray(mass, float),
              np.ascontiguousarray(cdf_anchor, float), np.ascontiguousarray(cdf_goals, float),
              np.ascontiguousarray(cdf_sight, float), np.ascontiguousarray(weights, float),
              np.ascontiguousarray(unseen, np.int64), np.ascontiguousarray(viewed.reshape(-1)), W, H, float(moved),
              float(sightings), bool(exclusive), bool(together), np.ascontiguousarray(unit_of, np.int64),
              np.uint64(int(rng.integers(0, 2 ** 63))), out_m, out_cell, out_kind)
    return out_m[:n], out_cell[:n], out_kind[:n]


def warm() -> None:
    """Compile (or load from the cache) the kernels on a tiny map."""
    if not AVAILABLE:
        return
    rows = np.array([[1.0, 1.0, 1.0, 0.0]])
    _all_spans(rows, 0.0, True, 3, 3)
    one = np.ones((1, 1), np.bool_)
    _relocate(one, np.zeros(1, np.int64), one, np.ones(1, np.bool_), rows, np.ones(1, np.bool_),
              np.zeros(1, np.int64), np.ones(1), np.ones((1, 9)), np.ones(9), np.ones(9), np.array([0.5, 0.3, 0.2]),
              np.arange(9, dtype=np.int64), np.zeros(9, np.bool_), 3, 3, 1.0, 0.0, True, False, np.zeros(1, np.int64),
              np.uint64(1), np.empty(1, np.int64),
              np.empty(1, np.int64), np.empty(1, np.int64))
    _miss_present(one, np.zeros(1, np.int64), np.zeros(1, np.bool_), np.zeros(1, np.int64), 1)
    placement_cdfs(np.ones((1, 9)), np.arange(9), np.ones((2, 9)), np.ones((2, 9)))
