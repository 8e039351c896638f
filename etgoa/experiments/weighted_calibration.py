"""Calibration over weighted records: a population's missions counted at their frequency.

Record i (predicted p_i, outcome y_i) carries weight w_i; with all weights equal every figure is the
usual unweighted one. Per bin b (10 equal bins over [0, 1], the last closed) with weight W_b of W:

    ECE   = sum_b (W_b / W) |o_b - p_b|        o_b, p_b the weighted means of y and p in bin b
    Brier = sum_i w_i (p_i - y_i)^2 / W

and two tests of H0 "every p_i is the true probability", weighted sums of independent terms:

    Spiegelhalter  Z = sum w_i (y_i - p_i)(1 - 2 p_i) / sqrt(sum w_i^2 (1 - 2 p_i)^2 p_i (1 - p_i))
    in the large   Z = sum w_i (y_i - p_i)            / sqrt(sum w_i^2 p_i (1 - p_i))

Spiegelhalter's z alone can miss a model that is off in the large where (1 - 2 p) is small or changes
sign, so both are reported. Each bin's interval is Wilson's at the bin's effective size
n_eff = W_b^2 / sum_b w_i^2 (Kish), which is its count when the weights are equal.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from etgoa.experiments.calibration import bin_index


def wilson(p_hat: float, n: float, z: float = 1.96) -> tuple[float, float]:
    """Wilson's 95 % interval for a proportion p_hat observed over (effective) n trials."""
    if n <= 0:
        return 0.0, 1.0
    d = 1 + z * z / n
    c = (p_hat + z * z / (2 * n)) / d
    h = z * math.sqrt(p_hat * (1 - p_hat) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _z(num: float, var: float) -> float | None:
    return None if var <= 0 else float(num / math.sqrt(var))


def weighted_calibration(predicted: Sequence[float], outcome: Sequence, weights: Sequence[float] | None = None,
                         bins: int = 10) -> dict:
    """{n, n_eff, ece, brier, mean_predicted, observed, spiegelhalter_z, citl_z, table}; table rows per bin:
    lo, hi, n (count), n_eff, predicted, observed, interval (Wilson at n_eff), gap."""
    p = np.asarray(predicted, float)
    y = np.asarray(outcome, float)
    w = np.ones_like(p) if weights is None else np.asarray(weights, float)
    if not p.shape == y.shape == w.shape:
        raise ValueError("predicted, outcome and weights differ in length")
    if len(p) and (p.min() < 0 or p.max() > 1):
        raise ValueError("predicted probabilities must lie in [0, 1]")
    if len(w) and w.min() < 0:
        raise ValueError("weights must be >= 0")
    W = float(w.sum())
    out = {"n": int(len(p)), "n_eff": float(W * W / float((w * w).sum())) if W > 0 else 0.0, "bins": bins}
    if W <= 0:
        return {**out, "ece": None, "brier": None, "mean_predicted": None, "observed": None,
                "spiegelhalter_z": None, "citl_z": None, "table": []}
    idx = bin_index(p, bins)
    table, ece = [], 0.0
    for b in range(bins):
        m = idx == b
        wb = float(w[m].sum())
        row = {"lo": b / bins, "hi": (b + 1) / bins, "n": int(m.sum()), "n_eff": 0.0, "predicted": None,
               "observed": None, "interval": None, "gap": None}
        if wb > 0:
            pred = float((w[m] * p[m]).sum() / wb)
            obs = float((w[m] * y[m]).sum() / wb)
            n_eff = wb * wb / float((w[m] ** 2).sum())
            row.update(n_eff=n_eff, predicted=pred, observed=obs, interval=list(wilson(obs, n_eff)), gap=obs - pred)
            ece += wb / W * abs(obs - pred)
        table.append(row)
    c = 1 - 2 * p
    v = p * (1 - p)
    return {**out, "ece": float(ece), "brier": float((w * (p - y) ** 2).sum() / W),
            "mean_predicted": float((w * p).sum() / W), "observed": float((w * y).sum() / W),
            "spiegelhalter_z": _z(float((w * (y - p) * c).sum()), float((w * w * c * c * v).sum())),
            "citl_z": _z(float((w * (y - p)).sum()), float((w * w * v).sum())), "table": table}
