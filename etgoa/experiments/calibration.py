"""Is the reported success probability honest? Reliability table and expected calibration error.

With B equal-width bins over [0, 1] (the last closed), bin b holding n_b of the N episodes,

    ECE = sum_b (n_b / N) |observed_b - predicted_b|

observed_b the fraction delivered and predicted_b the mean reported probability in bin b.
Beside it, Spiegelhalter's z needs no bins (H0: every p_i is the true probability):

    Z = sum_i (y_i - p_i)(1 - 2 p_i) / sqrt(sum_i (1 - 2 p_i)^2 p_i (1 - p_i))
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def bin_index(p: np.ndarray, bins: int) -> np.ndarray:
    return np.minimum((np.asarray(p, float) * bins).astype(np.int64), bins - 1)


def reliability_table(predicted: Sequence[float], outcome: Sequence[bool | int], bins: int = 10) -> list[dict]:
    """One row per bin: lo, hi, n, predicted (mean), observed (frequency), gap = observed - predicted."""
    p = np.asarray(predicted, float)
    y = np.asarray(outcome, float)
    if p.shape != y.shape:
        raise ValueError("predicted and outcome differ in length")
    if len(p) and (p.min() < 0 or p.max() > 1):
        raise ValueError("predicted probabilities must lie in [0, 1]")
    idx = bin_index(p, bins)
    rows = []
    for b in range(bins):
        m = idx == b
        n = int(m.sum())
        pred = float(p[m].mean()) if n else None
        obs = float(y[m].mean()) if n else None
        rows.append({"lo": b / bins, "hi": (b + 1) / bins, "n": n, "predicted": pred, "observed": obs,
                     "gap": None if n == 0 else obs - pred})
    return rows


def expected_calibration_error(table: Sequence[dict]) -> float:
    total = sum(r["n"] for r in table)
    if total == 0:
        return float("nan")
    return float(sum(r["n"] / total * abs(r["gap"]) for r in table if r["n"]))


def brier(predicted, outcome) -> float:
    p, y = np.asarray(predicted, float), np.asarray(outcome, float)
    return float(np.mean((p - y) ** 2)) if len(p) else float("nan")


def spiegelhalter(predicted, outcome) -> tuple[float | None, float | None]:
    """(Z, two-sided p) of Spiegelhalter's calibration test; (None, None) without variance."""
    p, y = np.asarray(predicted, float), np.asarray(outcome, float)
    var = float(np.sum((1 - 2 * p) ** 2 * p * (1 - p)))
    if var <= 0:
        return None, None
    z = float(np.sum((y - p) * (1 - 2 * p))) / math.sqrt(var)
    return z, math.erfc(abs(z) / math.sqrt(2))


def calibration(predicted, outcome, bins: int = 10) -> dict:
    predicted, outcome = list(predicted), list(outcome)
    table = reliability_table(predicted, outcome, bins)
    z, pz = spiegelhalter(predicted, outcome)
    return {"episodes": len(predicted),
            "bins": bins, "ece": expected_calibration_error(table), "brier": brier(predicted, outcome),
            "mean_predicted": float(np.mean(predicted)) if len(predicted) else None,
            "observed_rate": float(np.mean(outcome)) if len(outcome) else None,
            "spiegelhalter_z": z, "spiegelhalter_p": pz,
            # ECE over the bins below the top one: the top bin often holds most episodes and hides the rest
            "ece_below_top_bin": expected_calibration_error(table[:-1]),
            "episodes_below_top_bin": sum(r["n"] for r in table[:-1]), "table": table}
