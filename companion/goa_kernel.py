"""The GOA's reductions on the compiled path: every goal's outcome-class counts and forecast quantiles in one call.

`companion.goa.assess_goals` reads, per goal and outcome, how many rollouts fall in each ordered class, and
per goal the quantiles of the crater hits and of the arrival steps. In numpy that is a dozen calls on arrays
of G x n values; at 25 rollouts their fixed costs were a sixth of an assessment. Here one loop over the
rollouts gives the same integers (tests/companion/test_goa_all_goals.py), from which `assess_goals` makes
the same floats as on the numpy path.

Outcomes are passed as codes: 0 delivered (classes undelivered, delivered), 1 crater hits (class B - hits),
2 time (class E - #edges below the arrival step when delivered, else 0; the edges in `edges`).
"""
from __future__ import annotations

import numpy as np

from companion.rollout_kernel import AVAILABLE

DELIVERED, CRATER_HITS, TIME = 0, 1, 2

if AVAILABLE:
    from numba import njit

    @njit(cache=True, inline="always")
    def _position(q, size):
        # goa._at: the smallest value whose CDF reaches q, with the same doubles (q * size - 1e-9)
        return max(int(np.ceil(q * size - 1e-9)) - 1, 0)

    @njit(cache=True)
    def _quantiles_into(values, size, qs, out, g):
        """out[g, j] = the value at `_position(qs[j], size)` of values[:size] sorted, as np.sort would give it: by
        counting when the values span a short range (hits up to the breaking count, arrival steps up to the
        horizon: two sorts of 1000 per goal were most of a 1000-rollout GOA), else by sorting."""
        lo, hi = values[0], values[0]
        for c in range(1, size):
            v = values[c]
            lo = min(lo, v)
            hi = max(hi, v)
        if hi - lo > 4 * size + 64:
            ordered = np.sort(values[:size])
            for j in range(qs.shape[0]):
                out[g, j] = ordered[_position(qs[j], size)]
            return
        hist = np.zeros(hi - lo + 1, np.int64)
        for c in range(size):
            hist[values[c] - lo] += 1
        for j in range(qs.shape[0]):
            pos = _position(qs[j], size)
            seen, v = 0, 0
            while seen + hist[v] <= pos:  # the first value whose count takes the running total past pos
                seen += hist[v]
                v += 1
            out[g, j] = lo + v

    @njit(cache=True)
    def _scores(delivered, final_hits, reach_step, n, codes, edges, edge_start, breaking, qs, counts, n_delivered,
                hits_q, steps_q):
        """counts (O, G, K) of each outcome's classes per goal, n_delivered (G,), and per goal the quantiles qs of
        the final hits (hits_q (G, Q)) and of the delivered rollouts' arrival steps (steps_q (G, Q), rows with
        no delivery left as they are)."""
        G = n_delivered.shape[0]
        O = codes.shape[0]
        counts[:] = 0
        hits = np.empty(n, np.int64)
        arrived = np.empty(n, np.int64)
        for g in range(G):
            k = 0
            for c in range(n):
                i = g * n + c
                ok = delivered[i]
                hits[c] = final_hits[i]
                if ok:
                    arrived[k] = reach_step[i]
                    k += 1
                for o in range(O):
                    code = codes[o]
                    if code == DELIVERED:
                        rank = 1 if ok else 0
                    elif code == CRATER_HITS:
                        rank = breaking - min(final_hits[i], breaking)
                    else:
                        rank = 0
                        if ok:
                            below = 0  # searchsorted(edges, reach, "left"): edges strictly below
                            for e in range(edge_start[o], edge_start[o + 1]):
                                if edges[e] < reach_step[i]:
                                    below += 1
                            E = edge_start[o + 1] - edge_start[o]
                            rank = min(max(E - below, 0), E)
                    counts[o, g, rank] += 1
            n_delivered[g] = k
            _quantiles_into(hits, n, qs, hits_q, g)
            if k:
                _quantiles_into(arrived, k, qs, steps_q, g)


_coded: dict = {}
_last: list = [None, None, None]  # (outcomes, breaking hits, codes): a mission asks with the same tuple each time


def _codes(outcomes, breaking_hits: int):
    """(codes, edges, edge_start, classes per outcome, z* per outcome) of a tuple of outcomes: the same for every
    assessment of a mission, so made once."""
    if _last[0] is outcomes and _last[1] == breaking_hits:  # hashing the outcomes cost more than the loop
        return _last[2]
    key = (tuple(outcomes), int(breaking_hits))
    if key not in _coded:
        from companion.goa import outcome_classes

        codes, edges, start, ks, zs = [], [], [0], [], []
        for oc in outcomes:
            # the class count and z* from the numpy path's own function, on one rollout
            _, K, z = outcome_classes(oc, np.zeros(1, bool), np.zeros(1, np.int64), np.zeros(1, np.int64),
                                      breaking_hits)
            if oc.name == "delivered":
                codes.append(DELIVERED)
            elif oc.name == "crater_hits":
                codes.append(CRATER_HITS)
            else:
                codes.append(TIME)
                edges.extend(float(e) for e in (oc.bins or (oc.threshold,)))
            start.append(len(edges))
            ks.append(K)
            zs.append(z)
        if len(_coded) > 64:
            _coded.clear()
        _coded[key] = (np.array(codes, np.int64), np.array(edges, np.float64), np.array(start, np.int64), ks, zs)
    if isinstance(outcomes, tuple):  # immutable: the same object is the same outcomes
        _last[:] = [outcomes, breaking_hits, _coded[key]]
    return _coded[key]


def scores(ro, outcomes, breaking_hits: int, quantiles) -> tuple:
    """(per outcome (rows of per-goal class counts as tuples, z*), delivered per goal, per goal the hits'
    quantiles, per goal the arrivals' quantiles or None) of rollouts `ro` (n >= 1)."""
    codes, edges, start, ks, zs = _codes(outcomes, breaking_hits)
    G, n = len(ro.goals), ro.n
    counts = np.empty((len(codes), G, max(ks)), np.int64)
    n_delivered = np.empty(G, np.int64)
    Q = len(quantiles)
    hits_q, steps_q = np.empty((G, Q), np.int64), np.empty((G, Q), np.int64)
    _scores(np.asarray(ro.delivered, np.bool_), np.asarray(ro.final_hits, np.int64),
            np.asarray(ro.reach_step, np.int64), n, codes, edges, start, int(breaking_hits),
            np.asarray(quantiles, np.float64), counts, n_delivered, hits_q, steps_q)
    classes = [([tuple(row[:K]) for row in counts[o].tolist()], zs[o]) for o, K in enumerate(ks)]
    delivered = n_delivered.tolist()
    steps = [s if k else None for s, k in zip(steps_q.tolist(), delivered)]
    return classes, delivered, hits_q.tolist(), steps


def warm() -> None:
    """Compile (or load from the cache) the kernel for the dtypes an assessment passes."""
    if not AVAILABLE:
        return
    one = np.ones(2, np.int64)
    _scores(np.ones(2, np.bool_), one, one, 1, np.array([0, 1, 2], np.int64), np.ones(1), np.array([0, 0, 0, 1]), 3,
            np.array([0.5]), np.zeros((3, 2, 4), np.int64), np.zeros(2, np.int64), np.zeros((2, 1), np.int64),
            np.zeros((2, 1), np.int64))
