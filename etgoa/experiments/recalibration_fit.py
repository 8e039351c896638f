"""Fitting the reported probability's recalibration (mission_specs.recalibration) on a calibration run's records.

Per cell c of what the agent had seen (refuted, unmapped_seen, dust_seen, step bucket), a logistic map on the
logit of the raw probability, fitted by maximum a posteriori on the records' outcomes:

    q = sigmoid(a + exp(beta) x),  x = logit(clip(p, eps)),   a ~ N(0, SIGMA_SHIFT^2),  beta ~ N(0, SIGMA_LOG_SLOPE^2)

so the slope exp(beta) is positive (the map strictly increasing) and both parameters are pulled toward the
identity (a = 0, beta = 0): a cell with few records keeps nearly the raw p. Each record weighs its spec's
population weight over its spec's episodes, scaled so the weights add up to the records' number (the prior's
pull is then worth the same against any population's record count). The records are a calibration run's
(`etgoa experiment calibration --population P --split training`): only the training split may be fitted on.

`cross_fit` says how the map does out of sample on the training split itself: fitted on the episodes of one
half, applied to the other half's records, and the other way round.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

from mission_specs.recalibration import CellMap, Recalibration, Seen, reported_probability

SIGMA_SHIFT = 0.5  # a shift of 1 logit is two prior standard deviations: large against the misses measured
SIGMA_LOG_SLOPE = 0.5  # a slope outside [e^-1, e] likewise
STEP_EDGES = (10, 20, 30)  # one bucket per asked step of the calibration (0, 15, 25, 35)
ROLLOUTS = 1000  # the shipped specs' rollouts: eps = half a rollout's share


def raw(r: dict) -> float:
    """The raw probability of a record (a run with a recalibration keeps it beside the reported one)."""
    v = r.get("raw_predicted")
    return float(r["predicted"] if v is None else v)


def seen_of(r: dict) -> Seen:
    return Seen(r.get("refuted"), r.get("unmapped_seen"), r.get("dust_steps", 0) > 0, int(r["at"]))


def _fit_cell(x: np.ndarray, y: np.ndarray, w: np.ndarray, sigma_a: float, sigma_b: float) -> tuple[float, float]:
    def loss(theta):
        a, beta = theta
        s = math.exp(beta)
        eta = a + s * x
        q = 1.0 / (1.0 + np.exp(-eta))
        nll = float(np.sum(w * (np.logaddexp(0.0, eta) - y * eta)))
        r = w * (q - y)
        grad = np.array([r.sum() + a / sigma_a ** 2, float(np.sum(r * s * x)) + beta / sigma_b ** 2])
        return nll + 0.5 * (a / sigma_a) ** 2 + 0.5 * (beta / sigma_b) ** 2, grad

    res = minimize(loss, np.zeros(2), jac=True, method="L-BFGS-B")
    return float(res.x[0]), float(math.exp(res.x[1]))


def fit(records: Sequence[dict], weights: np.ndarray, eps: float = 0.5 / ROLLOUTS,
        step_edges: Sequence[int] = STEP_EDGES, provenance: dict | None = None,
        sigma_shift: float = SIGMA_SHIFT, sigma_log_slope: float = SIGMA_LOG_SLOPE) -> Recalibration:
    """A map for every cell the records reach (records whose belief keeps no account of what it saw are left out)."""
    probe = Recalibration(eps, tuple(step_edges), ())
    keys: dict[tuple, list[int]] = {}
    for i, r in enumerate(records):
        s = seen_of(r)
        if s.refuted is None or s.unmapped_seen is None:
            continue
        keys.setdefault((bool(s.refuted), bool(s.unmapped_seen), bool(s.dust_seen), probe.bucket(s.step)), []).append(i)
    w_all = np.asarray(weights, float)
    kept = [i for idx in keys.values() for i in idx]
    scale = len(kept) / w_all[kept].sum() if kept else 1.0
    cells = []
    for key in sorted(keys):
        idx = keys[key]
        p = np.clip([raw(records[i]) for i in idx], eps, 1.0 - eps)
        x = np.log(p / (1.0 - p))
        y = np.array([float(bool(records[i]["delivered"])) for i in idx])
        a, b = _fit_cell(x, y, w_all[idx] * scale, sigma_shift, sigma_log_slope)
        cells.append(CellMap(*key, a, b, len(idx)))
    prov = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in (provenance or {}).items()))
    return Recalibration(float(eps), tuple(int(e) for e in step_edges), tuple(cells), prov)


def applied(records: Sequence[dict], recal: Recalibration | None) -> list[dict]:
    """The records as they would have been reported with `recal` (raw_predicted kept): the same function the
    core reports with, on the same flags, so these equal a run with the map (tests/etgoa/test_recalibration.py)."""
    return [dict(r, raw_predicted=raw(r), predicted=reported_probability(recal, raw(r), seen_of(r))) for r in records]


def halves(records: Sequence[dict], episodes: int) -> tuple[list[int], list[int]]:
    """Record indices of episodes [0, episodes / 2) and the rest: the cross-fit's halves (every spec alike)."""
    cut = episodes // 2
    a = [i for i, r in enumerate(records) if int(r["episode"]) < cut]
    b = [i for i, r in enumerate(records) if int(r["episode"]) >= cut]
    return a, b


def cross_fit(records: Sequence[dict], weights: np.ndarray, episodes: int, **kw) -> tuple[list[dict], tuple]:
    """Every record as reported by the map fitted on the other half's episodes; and the two maps (A's, B's)."""
    a, b = halves(records, episodes)
    w = np.asarray(weights, float)
    fit_a = fit([records[i] for i in a], w[a], **kw)
    fit_b = fit([records[i] for i in b], w[b], **kw)
    out = list(records)
    for idx, recal in ((a, fit_b), (b, fit_a)):
        for i, r in zip(idx, applied([records[i] for i in idx], recal)):
            out[i] = r
    return out, (fit_a, fit_b)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return str(v)


def table_text(recal: Recalibration) -> str:
    """[prior.recalibration] as a prior file holds it (mission_specs/priors.py reads it back)."""
    lines = ["[prior.recalibration]  # the reported probability's monotone map per cell (mission_specs/recalibration.py)",
             f"eps = {_toml(recal.eps)}", f"step_edges = {_toml(list(recal.step_edges))}"]
    for c in recal.cells:
        lines += ["", "[[prior.recalibration.cells]]", f"refuted = {_toml(c.refuted)}",
                  f"unmapped_seen = {_toml(c.unmapped_seen)}", f"dust_seen = {_toml(c.dust_seen)}",
                  f"step_from = {c.step_from}", f"shift = {_toml(float(c.shift))}", f"slope = {_toml(float(c.slope))}",
                  f"n = {c.n}"]
    lines += ["", "[prior.recalibration.provenance]"] + [f"{k} = {_toml(v)}" for k, v in recal.provenance]
    return "\n".join(lines) + "\n"


def with_table(prior_text: str, recal: Recalibration) -> str:
    """A prior file's text with its [prior.recalibration] tables (if any) replaced by `recal`'s."""
    kept, skipping = [], False
    for line in prior_text.splitlines():
        head = line.strip()
        if head.startswith("["):
            name = head.strip("[]").split("]")[0].strip()
            skipping = name == "prior.recalibration" or name.startswith("prior.recalibration.")
        if not skipping:
            kept.append(line)
    while kept and not kept[-1].strip():
        kept.pop()
    return "\n".join(kept) + "\n\n" + table_text(recal)
