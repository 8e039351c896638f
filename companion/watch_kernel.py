"""The compiled path's per-step watch: the conditioned predictive's weights, SIs and absorb in compiled loops.

A step of watching for a trigger (`companion.core`: two SIs, absorbing the step, the outlook's check) was a
few dozen numpy calls on arrays of one weight per rollout. These kernels do the same arithmetic in the same
order, so they give the same floats: sums by numpy's own pairwise rule (`_pairwise`: blocks of eight
accumulators, halves above 128; what `np.add.reduce` does over a contiguous float64 vector), bincounts in
index order, and the absorb's exp(-|d| / bandwidth) read from a table numpy's exp made of the same whole
numbers d. tests/companion/test_watch_kernel.py holds them equal to the numpy predictive bit for bit.
"""
from __future__ import annotations

import numpy as np

from companion.rollout_kernel import AVAILABLE

if AVAILABLE:
    from numba import njit

    @njit(cache=True)
    def _block(a, lo, n):
        """numpy's pairwise sum of at most 128 numbers: eight running sums, then the rest one by one."""
        if n < 8:
            res = 0.0
            for i in range(lo, lo + n):
                res += a[i]
            return res
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        m = n - n % 8
        while i < m:
            j = lo + i
            r0 += a[j]
            r1 += a[j + 1]
            r2 += a[j + 2]
            r3 += a[j + 3]
            r4 += a[j + 4]
            r5 += a[j + 5]
            r6 += a[j + 6]
            r7 += a[j + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res

    @njit(cache=True)
    def _pairwise(a, lo, n):
        """numpy's pairwise sum of a[lo:lo + n]: above 128 numbers, the sum of its halves (the first half's length
        a multiple of eight). With a stack of its own: numba cannot cache a function that calls itself."""
        if n <= 128:
            return _block(a, lo, n)
        node_lo = np.empty(256, np.int64)
        node_n = np.empty(256, np.int64)
        join = np.empty(256, np.bool_)
        vals = np.empty(256)
        node_lo[0], node_n[0], join[0] = lo, n, False
        top, vtop = 1, 0
        while top > 0:
            top -= 1
            lo_, n_ = node_lo[top], node_n[top]
            if join[top]:  # both halves done: left + right, in that order
                vals[vtop - 2] = vals[vtop - 2] + vals[vtop - 1]
                vtop -= 1
            elif n_ <= 128:
                vals[vtop] = _block(a, lo_, n_)
                vtop += 1
            else:
                half = n_ // 2
                half -= half % 8
                node_lo[top], node_n[top], join[top] = lo_, n_, True
                node_lo[top + 1], node_n[top + 1], join[top + 1] = lo_ + half, n_ - half, False
                node_lo[top + 2], node_n[top + 2], join[top + 2] = lo_, half, False  # popped first: the left half
                top += 3
        return vals[0]

    @njit(cache=True)
    def step_weights(weights, alive_row):
        """(weights * alive_row, its sum): `ConditionedPredictions._w` and what covers() compares."""
        n = weights.shape[0]
        w = np.empty(n)
        for i in range(n):
            w[i] = weights[i] * (1.0 if alive_row[i] else 0.0)
        return w, 0.0 + _pairwise(w, 0, n)

    @njit(cache=True)
    def si_exact(values_row, w, total, e):
        """`companion.surprise.si_weighted` of e under the particles (values_row, w), total = the sum of w."""
        n = values_row.shape[0]
        if total <= 0.0 or e < 0 or n == 0:
            return 0.0
        V = 0
        for i in range(n):
            V = max(V, values_row[i] + 1)
        if e >= V:
            return 0.0
        mass = np.zeros(V)
        for i in range(n):
            mass[values_row[i]] += w[i]
        pe = mass[e] / total
        if pe <= 0.0:
            return 0.0
        bound = pe * (1.0 + 1e-9)  # ties up to rounding of the weighted sums, as si_weighted
        kept = np.empty(V)
        m = 0
        for v in range(V):
            p = mass[v] / total
            if p <= bound:
                kept[m] = p
                m += 1
        return 0.0 + _pairwise(kept, 0, m)

    @njit(cache=True)
    def absorbed(rows, observed, alive_row, n_particles, table):
        """The absorb's unnormalised weights and their sum: alive / N times exp(-|e_m - v_m| / bandwidth) per
        marginal, multiplied in the order given (rows[j] and observed[j] of the j-th observed marginal)."""
        n = alive_row.shape[0]
        w = np.empty(n)
        for i in range(n):
            w[i] = (1.0 if alive_row[i] else 0.0) / n_particles
        for j in range(rows.shape[0]):
            e = observed[j]
            for i in range(n):
                w[i] = w[i] * table[abs(rows[j, i] - e)]
        return w, 0.0 + _pairwise(w, 0, n)

    @njit(cache=True)
    def absorb_step(v0, v1, m, e0, e1, alive_row, n_particles, table):
        """`absorbed` of one step for m (1 or 2) observed marginals, straight from their (N,) predicted counts v0,
        v1 and observations e0, e1, in that order, with the numpy rule's checks made in the same pass:
        (w, total, 0), or status 1 where a count or an observation is negative (the numpy rule applies) or 2 where
        the table is too short (make it longer and ask again)."""
        n = alive_row.shape[0]
        w = np.empty(n)
        if e0 < 0 or (m > 1 and e1 < 0):
            return w, 0.0, 1
        for i in range(n):
            w[i] = (1.0 if alive_row[i] else 0.0) / n_particles
        for j in range(m):
            rows, e = (v0, e0) if j == 0 else (v1, e1)
            for i in range(n):
                v = rows[i]
                if v < 0:
                    return w, 0.0, 1
                d = abs(v - e)
                if d >= table.shape[0]:
                    return w, 0.0, 2
                w[i] = w[i] * table[d]
        return w, 0.0 + _pairwise(w, 0, n), 0

    @njit(cache=True)
    def outlook_terms(weights, delivered):
        """(sum w, sum (w / sum w) * delivered, sum (w / sum w)^2) by numpy's operations in numpy's order: the
        outlook's weighted delivery rate and effective sample size (`EtGoaCore._outlook_fell`)."""
        n = weights.shape[0]
        total = 0.0 + _pairwise(weights, 0, n)
        if total <= 0.0:  # the caller asks no more of it
            return total, 0.0, 0.0
        a, b = np.empty(n), np.empty(n)
        for i in range(n):
            w = weights[i] / total
            a[i] = w * delivered[i]
            b[i] = w * w
        return total, 0.0 + _pairwise(a, 0, n), 0.0 + _pairwise(b, 0, n)

    @njit(cache=True)
    def pairwise_sum(a):
        return 0.0 + _pairwise(a, 0, a.shape[0])


def warm() -> None:
    """Compile (or load from the cache) the kernels for the dtypes a step passes."""
    if not AVAILABLE:
        return
    w, total = step_weights(np.full(3, 1 / 3), np.ones(3, np.bool_))
    si_exact(np.zeros(3, np.int64), w, total, 0)
    absorbed(np.zeros((2, 3), np.int64), np.zeros(2, np.int64), np.ones(3, np.bool_), 3, np.ones(4))
    absorb_step(np.zeros(3, np.int64), np.zeros(3, np.int64), 2, 0, 0, np.ones(3, np.bool_), 3, np.ones(4))
    outlook_terms(w, np.ones(3))
    pairwise_sum(w)
