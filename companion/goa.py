"""Generalized Outcome Assessment (FaMSeC family) over Monte Carlo rollouts of the world model.

Per outcome, rollout results are binned into ordered classes (higher = better), z* is the
lowest acceptable class, and with order-1 partial moments over class ranks

    LPM = sum_{i < z*} (z* - i) p_i          UPM = sum_{i >= z*} (i - z* + 1) p_i

the margin of confidence is mapped into [0, 1]. Mappings:

    margin  ((UPM - LPM) / (UPM + LPM) + 1) / 2   Israelsen's margin, rescaled (default)
    expit   expit(UPM / LPM - 1)                   the HRI 2023 code (1 if LPM = 0, 0 if UPM = 0)
    tanh    tanh(0.15 UPM / LPM)                   the authors' later code (1 if LPM = 0)

The default is `margin` because for a binary outcome it equals the success probability,
so the confidence reported to operators is calibrated whenever the model is, and it is
continuous (expit jumps from 0.27 to 0 as p -> 0, and saturates near 1 for p > 0.9).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission_specs import Outcome

from companion import goa_kernel
from companion.rollouts import Rollouts

LABELS = ((0.9, "highly likely"), (0.6, "likely"), (0.4, "about even"), (0.1, "unlikely"), (0.0, "highly unlikely"))


def label(confidence: float) -> str:
    """The authors' semantic labels: [0,.1) highly unlikely ... >= .9 highly likely."""
    for lo, name in LABELS:
        if confidence >= lo:
            return name
    return LABELS[-1][1]


def partial_moments(pmf, z_star: int) -> tuple[float, float]:
    """(UPM, LPM) of order 1 over class ranks 0..K-1 with lowest acceptable class z*."""
    p = np.asarray(pmf, float)
    i = np.arange(len(p))
    lpm = float(((z_star - i) * p)[i < z_star].sum())
    upm = float(((i - z_star + 1) * p)[i >= z_star].sum())
    return upm, lpm


def map_confidence(upm: float, lpm: float, mapping: str = "margin") -> float:
    if mapping == "margin":
        s = upm + lpm
        return 0.5 if s == 0 else 0.5 * ((upm - lpm) / s + 1.0)
    if lpm == 0.0:
        return 1.0
    if mapping == "expit":
        if upm == 0.0:
            return 0.0
        return 1.0 / (1.0 + math.exp(-(upm / lpm - 1.0)))
    if mapping == "tanh":
        return math.tanh(0.15 * upm / lpm)
    raise ValueError(f"unknown GOA mapping {mapping!r}")


@dataclass(frozen=True)
class OutcomeAssessment:
    name: str
    confidence: float  # mapped GOA in [0, 1]
    label: str
    pmf: tuple[float, ...]  # over ordered classes, worst first
    z_star: int
    upm: float
    lpm: float

    def as_dict(self) -> dict:
        return {"confidence": self.confidence, "label": self.label, "pmf": list(self.pmf), "z_star": self.z_star,
                "upm": self.upm, "lpm": self.lpm}


@dataclass(frozen=True)
class GoalAssessment:
    goal: int
    name: str
    success_probability: float  # P(delivered), reported beside the mapped confidence
    outcomes: tuple[OutcomeAssessment, ...]
    forecast: dict | None = None  # the rollouts' spread, for a fan chart (`rollout_forecast`)
    # the rollouts' own fraction when a prior's recalibration reports another (mission_specs.recalibration); None:
    # success_probability is that fraction
    raw_probability: float | None = None

    @property
    def rollout_probability(self) -> float:
        """The rollouts' fraction that deliver, whatever is reported: what the core's own comparisons read."""
        return self.success_probability if self.raw_probability is None else self.raw_probability

    @property
    def confidence(self) -> float:
        return self.outcomes[0].confidence  # the delivery outcome drives goal choice

    @property
    def label(self) -> str:
        return self.outcomes[0].label

    def as_dict(self) -> dict:
        return {"name": self.name, "confidence": self.confidence, "label": self.label,
                "success_probability": self.success_probability,
                **({"raw_probability": self.raw_probability} if self.raw_probability is not None else {}),
                "outcomes": {o.name: o.as_dict() for o in self.outcomes},
                **({"forecast": self.forecast} if self.forecast is not None else {})}


def outcome_classes(outcome: Outcome, delivered, final_hits, reach_step, breaking_hits: int):
    """Rank each rollout into ordered classes (0 = worst); returns (ranks, n_classes, z*)."""
    if outcome.name == "delivered":
        return delivered.astype(np.int64), 2, 1
    if outcome.name == "crater_hits":  # fewer is better: rank = B - hits
        B = breaking_hits
        ranks = B - np.minimum(final_hits, B)
        return ranks.astype(np.int64), B + 1, int(B - min(outcome.threshold, B))
    # time: reached within edge 0 is best; later, undelivered or past the last edge is worst
    edges = np.asarray(outcome.bins or (outcome.threshold,), float)
    E = len(edges)
    ranks = np.where(delivered, E - np.searchsorted(edges, reach_step, side="left"), 0)
    z = int(E - np.searchsorted(edges, outcome.threshold, side="left"))
    return np.clip(ranks, 0, E).astype(np.int64), E + 1, max(z, 1)


FORECAST_QUANTILES = (0.1, 0.5, 0.9)


def rollout_forecast(delivered, final_hits, reach_step) -> dict:
    """What the rollouts toward one goal predict, as quantiles a ground station can draw against
    what happens: crater hits at the end of the rollout, and steps from now to the goal among the
    rollouts that deliver (None when none does). The outcomes' pmfs say how the confidence was
    made; these say when and how badly, which the pmfs bin away."""
    q = FORECAST_QUANTILES
    hits = _quantiles(final_hits, q) if len(final_hits) else None
    arrived = reach_step[delivered.astype(bool)]
    steps = _quantiles(arrived, q) if len(arrived) else None
    return {"quantiles": list(q), "hits": hits, "steps_to_goal": steps, "rollouts": int(len(final_hits))}


def _quantiles(a: np.ndarray, q) -> list:
    """np.quantile(a, q, method="inverted_cdf") (the smallest value whose CDF reaches q), by one sort:
    np.quantile's fixed cost was a third of a 25-rollout assessment. The 1e-9 keeps q n that floats
    just above an integer (0.1 x 30) on numpy's side of it."""
    s = np.sort(a)
    return s[np.maximum(np.ceil(np.asarray(q) * len(s) - 1e-9).astype(int) - 1, 0)].tolist()


_NEVER = np.iinfo(np.int64).max


def _at(size: int) -> list[int]:
    """The sorted positions `_quantiles` reads, in Python floats (the same doubles numpy computes there)."""
    return [max(math.ceil(q * size - 1e-9) - 1, 0) for q in FORECAST_QUANTILES]


def assess_goals(ro: Rollouts, names, outcomes, mapping: str, breaking_hits: int,
                 compiled: bool = False) -> list[GoalAssessment]:
    """Every goal's outcomes at once, (G, n) arrays a few numpy calls each: the same numbers as scoring goal by
    goal (`outcome_classes`, `partial_moments` and `rollout_forecast` on its columns), whose per-call cost was a
    third of a 25-rollout assessment. `compiled`: the counts and quantiles from one compiled loop
    (`companion.goa_kernel`), the same integers, so the same floats."""
    G, n = len(ro.goals), ro.n
    if compiled and n and goa_kernel.AVAILABLE:
        classes, delivered, hits, steps = goa_kernel.scores(ro, outcomes, breaking_hits, FORECAST_QUANTILES)
        out = []
        for j, g in enumerate(ro.goals.tolist()):
            results = tuple(_outcome(oc.name, counts[j], n, z, mapping) for oc, (counts, z) in zip(outcomes, classes))
            forecast = {"quantiles": list(FORECAST_QUANTILES), "hits": hits[j], "steps_to_goal": steps[j],
                        "rollouts": n}
            out.append(GoalAssessment(g, names[g], delivered[j] / n, results, forecast))
        return out
    d = ro.delivered.reshape(G, n)
    h, r = ro.final_hits.reshape(G, n), ro.reach_step.reshape(G, n)
    row = np.arange(G)[:, None]
    pmfs = []
    for oc in outcomes:
        ranks, K, z = outcome_classes(oc, d, h, r, breaking_hits)
        counts = np.bincount((ranks + K * row).reshape(-1), minlength=G * K)[:G * K].reshape(G, K)
        pmfs.append(((counts / max(n, 1)).tolist(), z))
    delivered = np.count_nonzero(d, axis=1)
    forecasts = _forecasts(d, h, r, delivered)
    delivered = delivered.tolist()
    out = []
    for j, g in enumerate(ro.goals.tolist()):
        results = []
        for oc, (pmf, z) in zip(outcomes, pmfs):
            upm, lpm = _moments(pmf[j], z)
            conf = map_confidence(upm, lpm, mapping)
            results.append(OutcomeAssessment(oc.name, conf, label(conf), tuple(pmf[j]), z, upm, lpm))
        out.append(GoalAssessment(g, names[g], delivered[j] / n if n else 0.0, tuple(results), forecasts[j]))
    return out


_OUTCOMES: dict = {}


def _outcome(name: str, counts: tuple, n: int, z: int, mapping: str) -> OutcomeAssessment:
    """One outcome's assessment from its class counts over n rollouts, as the numpy path makes it (its int64
    counts divided by n in float64: Python's int / int is the same correctly rounded double). A few rollouts fall
    into few patterns of counts, and the assessment is immutable, so one is kept per pattern."""
    key = (name, counts, n, z, mapping)
    hit = _OUTCOMES.get(key)
    if hit is None:
        pmf = [c / n for c in counts]
        upm, lpm = _moments(pmf, z)
        conf = map_confidence(upm, lpm, mapping)
        if len(_OUTCOMES) > 4096:
            _OUTCOMES.clear()
        hit = _OUTCOMES[key] = OutcomeAssessment(name, conf, label(conf), tuple(pmf), z, upm, lpm)
    return hit


def _moments(pmf: list, z: int) -> tuple[float, float]:
    """`partial_moments` of a short pmf in plain Python: numpy sums fewer than 8 terms left to right, so
    the floats are the same; longer ones go to numpy."""
    if len(pmf) >= 8:
        return partial_moments(pmf, z)
    lpm, upm = 0.0, 0.0
    for i, p in enumerate(pmf):
        if i < z:
            lpm += (z - i) * p
        else:
            upm += (i - z + 1) * p
    return upm, lpm


SHORT_ROWS = 64  # rollouts per goal up to which Python's sort of a row beats numpy's per-call cost (~4x at 25)


def _forecasts(d: np.ndarray, h: np.ndarray, r: np.ndarray, delivered: np.ndarray) -> list[dict]:
    """`rollout_forecast` of each goal's row, by two sorts for all goals (short rows: each sorted in Python, the
    same integers)."""
    G, n = d.shape
    if n <= SHORT_ROWS:
        out, at = [], _at(n)
        for hr, dr, rr, k in zip(h.tolist(), d.tolist(), r.tolist(), delivered.tolist()):
            hs = sorted(hr)
            arrived = sorted(x for x, ok in zip(rr, dr) if ok)
            out.append({"quantiles": list(FORECAST_QUANTILES), "hits": [hs[i] for i in at] if n else None,
                        "steps_to_goal": [arrived[i] for i in _at(k)] if k else None, "rollouts": n})
        return out
    hits = np.sort(h, axis=1)[:, _at(n)].tolist() if n else [None] * G
    # undelivered rollouts sorted past every delivered one, so row g's first delivered[g] are its arrivals
    arrived = np.sort(np.where(d, r, _NEVER), axis=1)
    out = []
    for j, k in enumerate(delivered.tolist()):
        steps = arrived[j, _at(k)].tolist() if k else None
        out.append({"quantiles": list(FORECAST_QUANTILES), "hits": hits[j], "steps_to_goal": steps, "rollouts": n})
    return out


def choose_goal(assessments: list[GoalAssessment], goal_xy: np.ndarray, x: float, y: float) -> int:
    """argmax of delivery confidence; ties go to the closest goal, then the lowest index."""
    best = max(a.confidence for a in assessments)
    tied = [a.goal for a in assessments if a.confidence >= best - 1e-12]
    if len(tied) == 1:  # no tie to break: the distances are not needed
        return tied[0]
    return min(tied, key=lambda g: (math.hypot(goal_xy[g, 0] - x, goal_xy[g, 1] - y), g))