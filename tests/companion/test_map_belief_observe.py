"""The map belief's observe path against its plain definition, and the predictive's per-step weights.

`MapBelief.update` reads only the box around the rover, keys each row once and leaves `seen` as it was when
nothing changed; `reference_update` below is the definition it replaced: whole-grid masks, every row keyed
at every step, `seen` rebuilt at every step. Both must leave a belief in the same state, bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from companion.map_belief import KINDS, MapBelief, MapPrior
from companion.predictives import ConditionedPredictions
from mission_specs.model.hazards import as_hazards, hazard_keys


def reference_update(b: MapBelief, x: float, y: float, det: np.ndarray, blind: bool) -> bool:
    det = np.asarray(det, float).reshape(-1, 4)
    fov, (W, H) = b.fov_radius, b.size
    changed = False
    reach = b.typical_r + fov
    every = np.hypot(b.cell_xy[:, 0] - x, b.cell_xy[:, 1] - y).reshape(W, H) <= reach
    newly = every & ~b.viewed & (not blind)
    if newly.any():
        b.viewed |= newly
        changed = True
    used = np.zeros(len(det), bool)
    free: dict = {}
    for j, key in enumerate(hazard_keys(det)):
        free.setdefault(key, []).append(j)
    for v in free.values():
        v.reverse()

    def take_all(rows):
        out = []
        for key in hazard_keys(rows):
            js = free.get(key)
            j = js.pop() if js else -1
            if j >= 0:
                used[j] = True
            out.append(j)
        return out

    p, confirmed = b.prior_hazards, []
    if len(p):
        in_view = np.hypot(p[:, 0] - x, p[:, 1] - y) <= p[:, 2] + fov
        if in_view.any():
            rows, ids = p[in_view], b.prior_ids[in_view]
            unseen = np.zeros(len(rows), bool)
            for i, (row, j) in enumerate(zip(rows, take_all(rows))):
                b.a[int(row[3])] += j >= 0
                b.b[int(row[3])] += j < 0 and not blind
                if j >= 0:
                    confirmed.append(det[j])
                    b.confirmed_ids.append(int(ids[i]))
                elif not blind:
                    b.refuted_ids.append(int(ids[i]))
                unseen[i] = j < 0 and blind
            b.prior_hazards = np.vstack([p[~in_view], rows[unseen]])
            b.prior_ids = np.concatenate([b.prior_ids[~in_view], ids[unseen]])
            changed = True
    s = b.seen
    keep = np.ones(len(s), bool)
    if len(s):
        in_view = np.flatnonzero(np.hypot(s[:, 0] - x, s[:, 1] - y) <= s[:, 2] + fov)
        for i, j in zip(in_view, take_all(s[in_view])):
            if j < 0 and not blind:
                keep[i] = False
                b.vanished += 1
                b.b[int(s[i, 3])] += 1.0
    unmapped = det[~used]
    if len(unmapped):
        cx = np.clip(np.rint(unmapped[:, 0]), 0, W - 1).astype(int)
        cy = np.clip(np.rint(unmapped[:, 1]), 0, H - 1).astype(int)
        kinds = unmapped[:, 3].astype(int)
        for k in KINDS:
            of_k = kinds == k
            if of_k.any():
                np.add.at(b.unmapped_seen[k], (cx[of_k], cy[of_k]), 1.0)
                b.b[k] += float(of_k.sum())
    if len(unmapped) or not keep.all():
        changed = True
    b.seen = np.vstack([s[keep], np.array(confirmed).reshape(-1, 4), unmapped])
    if len(b.seen) > b.max_seen:
        b.forgotten += len(b.seen) - b.max_seen
        b.seen = b.seen[-b.max_seen:]
    if changed:
        b.version += 1
    return changed


def state(b: MapBelief) -> tuple:
    arrays = (b.seen, b.prior_hazards, b.prior_ids, b.viewed, *(b.unmapped_seen[k] for k in KINDS))
    return (tuple((a.dtype.str, a.shape, a.tobytes()) for a in arrays),
            (b.a, b.b, b.refuted_ids, b.confirmed_ids, b.vanished, b.version, b.forgotten))


def a_walk(seed: int, W: int = 24, H: int = 18):
    """A chart, a truth that differs from it, and a walk that reports what is in view of the truth: detections of
    the chart's hazards (so confirmations), hazards the chart lacks, hazards dropped (blind steps, refutations),
    duplicates on one cell, positions between cells and off the grid."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(5, 40))
    chart = np.column_stack([rng.integers(0, W, k), rng.integers(0, H, k), rng.choice([1.0, 2.0], k),
                             rng.integers(0, 2, k)]).astype(float)
    chart = np.vstack([chart, chart[:2]])  # equal hazards on one cell
    truth = np.vstack([chart[rng.random(len(chart)) < 0.7],
                       np.column_stack([rng.integers(0, W, 8), rng.integers(0, H, 8), np.full(8, 1.5),
                                        rng.integers(0, 2, 8)]).astype(float)])
    x, y = float(rng.integers(0, W)), float(rng.integers(0, H))
    steps = []
    for t in range(80):
        x = float(np.clip(x + rng.integers(-1, 2), -1, W))
        y = float(np.clip(y + rng.integers(-1, 2), -1, H))
        px, py = (x + rng.normal(0, 0.7), y + rng.normal(0, 0.7)) if rng.random() < 0.15 else (x, y)
        if t == 40:  # the world changes half-way: some of what was seen goes
            truth = truth[rng.random(len(truth)) < 0.6]
        d = np.hypot(truth[:, 0] - px, truth[:, 1] - py) <= truth[:, 2] + 4.0
        det = truth[d]
        blind = bool(rng.random() < 0.2)
        if blind and len(det):
            det = det[rng.random(len(det)) < 0.5]
        steps.append((px, py, det, blind))
    return chart, steps


@pytest.mark.parametrize("seed", range(12))
def test_observe_equals_its_plain_definition_bit_for_bit(seed):
    chart, steps = a_walk(seed)
    prior = MapPrior(group_link=3.0)
    fast, ref = (MapBelief(chart, 4.0, (24, 18), prior, np.array([[3.0, 3.0], [20.0, 15.0]])) for _ in range(2))
    for x, y, det, blind in steps:
        # the observation's Hazard objects on one, the array on the other: update takes either
        got = fast.update(x, y, as_hazards(det) if seed % 2 else det, blind)
        assert got == reference_update(ref, x, y, det, blind)
        assert state(fast) == state(ref)
    assert fast.confirmed_ids and fast.version > 10


def test_the_walks_reach_every_branch_of_observe():
    """What the equality above is worth: over its walks, prior hazards refuted, seen ones gone, hazards no map had."""
    reached = {"refuted": 0, "vanished": 0, "unmapped": 0, "blind": 0}
    for seed in range(12):
        chart, steps = a_walk(seed)
        b = MapBelief(chart, 4.0, (24, 18), MapPrior(group_link=3.0))
        for x, y, det, blind in steps:
            b.update(x, y, det, blind)
            reached["blind"] += blind
        reached["refuted"] += len(b.refuted_ids)
        reached["vanished"] += b.vanished
        reached["unmapped"] += int(sum(b.unmapped_seen[k].sum() for k in KINDS))
    assert all(v > 5 for v in reached.values()), reached


def test_a_fresh_belief_of_a_chart_met_before_is_its_own():
    """The chart's groups and placement are kept per process: a belief changing its copies changes no other."""
    chart, _ = a_walk(3)
    anchors = np.array([[3.0, 3.0], [20.0, 15.0]])
    a = MapBelief(chart, 4.0, (24, 18), MapPrior(), anchors)
    want = (a.group.copy(), tuple(p.copy() for p in a._placement), a.cell_xy.copy())
    a.group[:] = 99
    a._placement[0][:] = -1.0
    a.cell_xy[:] = -5
    b = MapBelief(chart.copy(), 4.0, (24, 18), MapPrior(), anchors)
    assert np.array_equal(b.group, want[0]) and np.array_equal(b.cell_xy, want[2])
    assert all(np.array_equal(p, q) for p, q in zip(b._placement, want[1]))


def test_the_predictives_step_weights_follow_each_absorbed_step():
    """The weights times a step's alive mask are kept between a step's questions; after absorb (new weights)
    and at another step they must be worked out afresh: every answer equals the definition's, from the
    predictive's weights as they are at the question."""
    rng = np.random.default_rng(4)
    T, N = 30, 200
    values = {"craters": rng.integers(0, 4, (T, N)), "dust": rng.integers(0, 3, (T, N))}
    alive = np.cumsum(rng.random((T, N)) < 0.04, axis=0) == 0
    p = ConditionedPredictions.from_samples(values, alive)

    def si(k, m, e):
        return p.si.weighted(p.values[m][k - 1], p.weights * p.alive[k - 1], e)

    def covers(k):
        return 1 <= k <= T and (p.weights * p.alive[k - 1]).sum() > 1e-300

    asked = 0
    for k in range(1, T + 1):
        obs = {"craters": int(rng.integers(0, 4)), "dust": int(rng.integers(0, 3))}
        assert p.covers(k) == covers(k)
        if not covers(k):
            continue
        for m, e in obs.items():
            assert p.surprise(k, m, e) == si(k, m, e)
        before = p.weights
        p.absorb(k, obs)
        assert p.weights is not before
        for m, e in obs.items():  # the same step asked again, under the weights absorb just made
            assert p.surprise(k, m, e) == si(k, m, e)
            asked += 1
        assert p.covers(k + 1) == covers(k + 1)
    assert asked > 20
