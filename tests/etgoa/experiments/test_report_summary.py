"""Every report.md starts with a summary: one verdict per hypothesis or target, and a miss is said to
be within the noise of its n only when the data do not exclude the target (etgoa/experiments/verdicts.py)."""
from __future__ import annotations

import numpy as np
import pytest

from etgoa.experiments import calibration_experiment, stats, verdicts


def deliveries(k: int, n: int) -> list[int]:
    return [1] * k + [0] * (n - k)


def performance_results(dynamic: dict, n: int = 100) -> dict:
    """Experiment 1's results as the experiment writes them, from delivery counts per strategy."""
    counts = {"static": {"random": 40, "goa": 90, "etgoa": 90}, "dynamic": dynamic}
    per = {env: {s: deliveries(k, n) for s, k in by_s.items()} for env, by_s in counts.items()}
    envs = {env: {s: {"deliveries": k, "episodes": n} for s, k in by_s.items()} for env, by_s in counts.items()}
    return {"environments": envs, "stats": stats.performance_stats(per)}


def line(found, name):
    return next(v for v in found if v.name == name)


def test_a_miss_at_z_near_one_is_within_noise():
    # dynamic: ET-GOA 55 of 100 against GOA's 48: the right way, z about +1, not significant
    found = verdicts.performance_verdicts(performance_results({"random": 20, "goa": 48, "etgoa": 55}))
    h1, h2 = line(found, "H1"), line(found, "H2")
    assert h1.held and not h2.held and h2.within_noise is True
    assert "etgoa > goa: diff +0.07" in h2.evidence and "z +1.0" in h2.evidence
    assert h2.line().startswith("- **H2 missed, within noise**")
    text = "\n".join(verdicts.summary(found))
    assert text.startswith("## Summary\n\n1 of 2 held. 1 missed: 1 within the noise of its n")


def test_a_miss_the_data_contradict_is_beyond_noise():
    # dynamic: ET-GOA 30 of 100 against GOA's 60: significantly the wrong way
    found = verdicts.performance_verdicts(performance_results({"random": 20, "goa": 60, "etgoa": 30}))
    h2 = line(found, "H2")
    assert not h2.held and h2.within_noise is False
    assert "etgoa > goa: diff -0.30 (p 1.3e-05, z -4.5, 95 % CI -0.43..-0.17) -> no, beyond noise" in h2.evidence
    assert "etgoa > random: diff +0.10 (p 0.265, z +1.6, 95 % CI -0.02..+0.22) -> no, within noise" in h2.evidence
    assert h2.line().startswith("- **H2 MISSED, beyond noise**")
    assert "1 missed: 0 within the noise of their n" in "\n".join(verdicts.summary(found))


def test_goa_and_etgoa_differing_is_a_miss_beyond_noise():
    res = performance_results({"random": 20, "goa": 48, "etgoa": 90})
    res["environments"]["static"]["etgoa"]["deliveries"] = 60  # static: GOA 90, ET-GOA 60: they differ
    res["stats"] = stats.performance_stats({env: {s: deliveries(v["deliveries"], 100) for s, v in by_s.items()}
                                            for env, by_s in res["environments"].items()})
    h1 = line(verdicts.performance_verdicts(res), "H1")
    assert not h1.held and h1.within_noise is False and "goa ~ etgoa: diff +0.30" in h1.evidence


def table(rows):
    return [{"n": n, "predicted": p, "observed": o} for n, p, o in rows]


def test_a_calibration_miss_is_within_noise_when_a_calibrated_agent_shows_as_much_at_this_n():
    # n = 100 over ten bins: chance alone moves each bin's observed frequency by ~0.15
    rows = table((10, 0.05 + 0.1 * b, 0.05 + 0.1 * b + (0.1 if b % 2 else -0.1)) for b in range(1, 9))
    v = verdicts.calibration_verdict("small", rows, 0.1, 0.3)
    assert not v.held and v.within_noise is True
    assert "a calibrated agent at n 80 reaches" in v.evidence
    floor = verdicts.calibrated_ece_95(rows)
    assert 0.1 < floor < 0.3 and floor == verdicts.calibrated_ece_95(rows)  # fixed seed: the same every time


def test_a_calibration_miss_at_large_n_or_large_z_is_beyond_noise():
    big = table([(1000, 0.9, 0.8)])
    v = verdicts.calibration_verdict("big", big, 0.1, 10.5)
    assert not v.held and v.within_noise is False
    assert verdicts.calibrated_ece_95(big) < 0.03  # at n = 1000 in one bin, chance gives far less than 0.1
    # |z| under 2 but an ECE no calibrated agent shows at this n: the bins disagree beyond noise
    assert verdicts.calibration_verdict("cancelling", big, 0.1, 1.0).within_noise is False
    assert verdicts.calibration_verdict("met", big, 0.03, 1.0).held


def difficulty_results(shift_after: float, sd: float = 0.2, n: int = 50) -> dict:
    rng = np.random.default_rng(5)
    points = {"easy_hard_easy": {"initial": 0.9 + sd * rng.standard_normal(n), "after_first": None},
              "hard_easy_hard": {"initial": 0.5 + sd * rng.standard_normal(n), "after_first": None}}
    # after the first event the hard_easy_hard arm is expected higher; shift_after is its lead
    points["easy_hard_easy"]["after_first"] = 0.5 + sd * rng.standard_normal(n)
    points["hard_easy_hard"]["after_first"] = 0.5 + shift_after + sd * rng.standard_normal(n)
    phases = {"easy_hard_easy": ["easy", "hard"], "hard_easy_hard": ["hard", "easy"]}
    return {"stats": stats.difficulty_stats({a: {k: list(v) for k, v in p.items()} for a, p in points.items()}, phases)}


@pytest.mark.parametrize("shift, within", [(0.03, True), (-0.03, True), (-0.3, False)])
def test_h3_misses_within_and_beyond_noise(shift, within):
    (h3,) = verdicts.difficulty_verdicts(difficulty_results(shift))
    t = difficulty_results(shift)["stats"]["points"]["after_first"]["t"]
    assert not h3.held and h3.within_noise is within
    assert (abs(t) < 2) is within  # the cases are what they claim: a small t, or a large one the wrong way
    assert ("within noise" if within else "beyond noise") in h3.evidence


def test_the_calibration_report_starts_with_its_summary_and_labels_its_table():
    rows = table((10, 0.05 + 0.1 * b, 0.05 + 0.1 * b + (0.1 if b % 2 else -0.1)) for b in range(1, 9))
    def k(ece, z, t):
        return {"n": sum(r["n"] for r in t), "ended_before": 0, "mean_predicted": 0.5, "observed": 0.5,
                "ece": ece, "brier": 0.2, "spiegelhalter_z": z, "table": t, "by_evidence": {}}
    results = {"seed": 1, "episodes": 80, "settings": "test", "jobs": 1, "timing": {"experiment_s": 1.0},
               "summary": {"specA": {"0": k(0.1, 0.3, rows), "15": k(0.02, 0.5, rows)},
                           "specB": {"0": k(0.1, 10.5, table([(1000, 0.9, 0.8)]))}}}
    text = calibration_experiment.report(results)
    head = text.split("## Setup")[0]
    assert text.startswith("# Calibration in mission: seed 1, 80 episodes per spec\n\n## Summary\n\n")
    assert "2 missed: 1 within the noise" in head
    assert "- **specA**: held at k = 15; missed at k = 0, **within noise**" in head
    assert "- **specB**: held nowhere; missed at k = 0, **beyond noise**" in head
    assert "| specA | 0 | 80 |" in text and "| missed, within noise |" in text and "| MISSED, beyond noise |" in text
