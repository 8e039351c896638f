"""The statistics of the paper's two experiments, as pure functions of per-episode values.

Experiment 1 (deliveries, 0/1 per episode): static vs dynamic (Student t over the pooled
episodes, as the paper's t(598)), one-way ANOVA per environment, Tukey HSD pairs, and the
verdicts of hypotheses 1 and 2. Experiment 2 (confidence per episode at the initial
assessment and after each event): Welch t per point between the arms, and hypothesis 3
with its direction. Missing values (None / NaN) are dropped; every test reports its n.
"""
from __future__ import annotations

import math
import warnings
from typing import Mapping, Sequence

import numpy as np

ALPHA = 0.05
PAPER_CONDITIONS = ("random", "goa", "etgoa")  # the paper's three; "periodic" is our extra baseline


def _scipy_stats():
    """scipy.stats, imported at the first test: it takes about a second of one core, and an experiment
    imports this module before it starts its workers but tests only after their episodes."""
    from scipy import stats

    return stats


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def values(xs) -> np.ndarray:
    """Floats with None and NaN dropped."""
    a = np.array([np.nan if x is None else float(x) for x in xs], float)
    return a[~np.isnan(a)]


def _num(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) or math.isinf(x) else x


def significant(p: float | None, alpha: float = ALPHA) -> bool:
    return p is not None and p < alpha


def t_test(a, b, welch: bool) -> dict:
    """Two-sample t-test of a vs b (Welch when welch, else Student's pooled variance)."""
    a, b = values(a), values(b)
    out = {"n_a": int(len(a)), "n_b": int(len(b)),
           "mean_a": _num(a.mean()) if len(a) else None, "mean_b": _num(b.mean()) if len(b) else None,
           "sd_a": _num(a.std(ddof=1)) if len(a) > 1 else None, "sd_b": _num(b.std(ddof=1)) if len(b) > 1 else None,
           "test": "welch" if welch else "student", "t": None, "df": None, "p": None}
    if len(a) < 2 or len(b) < 2:
        return out
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        r = _scipy_stats().ttest_ind(a, b, equal_var=not welch)
    out.update(t=_num(r.statistic), df=_num(r.df), p=_num(r.pvalue))
    return out


def welch_t(a, b) -> dict:
    return t_test(a, b, welch=True)


def student_t(a, b) -> dict:
    return t_test(a, b, welch=False)


def anova(groups: Mapping[str, Sequence]) -> dict:
    """One-way ANOVA over the groups: F(k - 1, N - k)."""
    data = [values(v) for v in groups.values()]
    k, n = len(data), sum(len(d) for d in data)
    out = {"groups": list(groups), "F": None, "df_between": k - 1, "df_within": n - k, "p": None}
    if k < 2 or any(len(d) < 1 for d in data) or n - k < 1:
        return out
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        r = _scipy_stats().f_oneway(*data)
    out.update(F=_num(r.statistic), p=_num(r.pvalue))
    return out


def tukey(groups: Mapping[str, Sequence]) -> dict:
    """Tukey HSD for every pair: {"a vs b": {"diff": mean a - mean b, "p": p}}."""
    names = list(groups)
    data = [values(groups[g]) for g in names]
    out = {}
    res = None
    if len(data) >= 2 and all(len(d) >= 2 for d in data):
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            res = _scipy_stats().tukey_hsd(*data)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            diff = float(data[i].mean() - data[j].mean()) if len(data[i]) and len(data[j]) else float("nan")
            p = _num(res.pvalue[i, j]) if res is not None else None
            if p is None and res is not None and diff == 0.0:
                p = 1.0  # every value equal in both groups (and no variance anywhere): no difference
            out[f"{names[i]} vs {names[j]}"] = {"diff": _num(diff), "p": p}
    return out


def pair(tk: Mapping[str, dict], a: str, b: str) -> dict:
    """The Tukey entry for a vs b, oriented so that diff = mean a - mean b."""
    if f"{a} vs {b}" in tk:
        return dict(tk[f"{a} vs {b}"])
    e = dict(tk[f"{b} vs {a}"])
    e["diff"] = None if e["diff"] is None else -e["diff"]
    return e


def greater(tk, a: str, b: str, alpha: float = ALPHA) -> dict:
    """Check "a delivers significantly more than b"."""
    e = pair(tk, a, b)
    e["holds"] = bool(significant(e["p"], alpha) and (e["diff"] or 0.0) > 0)
    return e


def no_difference(tk, a: str, b: str, alpha: float = ALPHA) -> dict:
    e = pair(tk, a, b)
    e["holds"] = not significant(e["p"], alpha)
    return e


def mcnemar(a: Sequence, b: Sequence) -> dict:
    """Exact McNemar test of paired 0/1 outcomes: of the pairs that differ, is a's share 1/2?"""
    x, y = np.asarray(a, bool), np.asarray(b, bool)
    only_a, only_b = int((x & ~y).sum()), int((~x & y).sum())
    n = only_a + only_b
    p = float(_scipy_stats().binomtest(only_a, n, 0.5).pvalue) if n else 1.0
    return {"n": int(len(x)), "only_a": only_a, "only_b": only_b, "p": p}


def against_periodic(environments: Mapping[str, Mapping[str, dict]], alpha: float = ALPHA) -> dict:
    """The compute claim per environment: ET-GOA's deliveries against periodic re-assessment's on the
    same episodes (paired McNemar), and its assessments per episode as a share of periodic's."""
    out = {}
    for env, by_s in environments.items():
        if "etgoa" not in by_s or "periodic" not in by_s:
            continue
        e, q = by_s["etgoa"], by_s["periodic"]
        test = mcnemar(e["delivered"], q["delivered"])
        ratio = e["assessments_mean"] / q["assessments_mean"] if q["assessments_mean"] else None
        out[env] = {"deliveries": [e["deliveries"], q["deliveries"]], "mcnemar": test,
                    "assessments": [e["assessments_mean"], q["assessments_mean"]], "ratio": ratio,
                    "not_fewer": e["deliveries"] >= q["deliveries"] or not significant(test["p"], alpha),
                    "at_most_half": ratio is not None and ratio <= 0.5}
    return out


def performance_stats(deliveries: Mapping[str, Mapping[str, Sequence]], alpha: float = ALPHA,
                      conditions: Sequence[str] = PAPER_CONDITIONS) -> dict:
    """deliveries[environment][strategy] = per-episode 0/1."""
    out: dict = {"alpha": alpha, "conditions": list(conditions), "per_environment": {}}
    for env, by_strat in deliveries.items():
        paper = {s: by_strat[s] for s in conditions if s in by_strat}
        out["per_environment"][env] = {
            "anova": anova(paper), "tukey": tukey(paper),
            "anova_all": anova(by_strat), "tukey_all": tukey(by_strat)}
    if "static" in deliveries and "dynamic" in deliveries:
        pool = lambda env, strats: [x for s in strats if s in deliveries[env] for x in deliveries[env][s]]
        out["environment"] = student_t(pool("static", conditions), pool("dynamic", conditions))
        out["environment_all"] = student_t(pool("static", deliveries["static"]), pool("dynamic", deliveries["dynamic"]))
    out["hypotheses"] = performance_hypotheses(out["per_environment"], alpha)
    return out


def performance_hypotheses(per_env: Mapping[str, dict], alpha: float = ALPHA) -> dict:
    """H1 (static: GOA and ET-GOA > random, GOA ~ ET-GOA) and H2 (dynamic: ET-GOA > GOA, random).

    Judged on Tukey HSD over the paper's three conditions, as the paper did.
    """
    out = {}

    def have(env):
        return env in per_env and {"random", "goa", "etgoa"} <= set(per_env[env]["anova"]["groups"])

    if have("static"):
        tk = per_env["static"]["tukey"]
        checks = {"goa > random": greater(tk, "goa", "random", alpha),
                  "etgoa > random": greater(tk, "etgoa", "random", alpha),
                  "goa ~ etgoa": no_difference(tk, "goa", "etgoa", alpha)}
        out["H1"] = {"statement": "static: GOA and ET-GOA both deliver more than random; GOA and ET-GOA do not differ",
                     "holds": all(c["holds"] for c in checks.values()), "checks": checks}
    if have("dynamic"):
        tk = per_env["dynamic"]["tukey"]
        checks = {"etgoa > goa": greater(tk, "etgoa", "goa", alpha),
                  "etgoa > random": greater(tk, "etgoa", "random", alpha)}
        out["H2"] = {"statement": "dynamic: ET-GOA delivers more than both GOA and random",
                     "holds": all(c["holds"] for c in checks.values()), "checks": checks}
    return out


def expected_higher(phases: Mapping[str, Sequence[str]], k: int) -> str | None:
    """The arm expected to report more confidence in phase k: the one whose phase is 'easy'."""
    easy = [arm for arm, ph in phases.items() if k < len(ph) and ph[k] == "easy"]
    hard = [arm for arm, ph in phases.items() if k < len(ph) and ph[k] == "hard"]
    return easy[0] if len(easy) == 1 and len(hard) == 1 else None


def difficulty_stats(points: Mapping[str, Mapping[str, Sequence]], phases: Mapping[str, Sequence[str]],
                     alpha: float = ALPHA) -> dict:
    """points[arm][point] = per-episode confidence (None where missing); two arms.

    phases[arm] = the arm's difficulty per phase, e.g. ["easy", "hard", "easy"].
    """
    arms = list(points)
    if len(arms) != 2:
        raise ValueError(f"difficulty needs exactly two arms, got {arms}")
    a, b = arms
    out: dict = {"alpha": alpha, "arms": arms, "points": {}}
    checks = {}
    for k, name in enumerate(points[a]):
        test = welch_t(points[a][name], points[b][name])
        hi = expected_higher(phases, k)
        test["expected_higher"] = hi
        diff = None if test["mean_a"] is None or test["mean_b"] is None else test["mean_a"] - test["mean_b"]
        right_way = hi is not None and diff is not None and (diff > 0 if hi == a else diff < 0)
        test["right_direction"] = bool(right_way)
        test["holds"] = bool(right_way and significant(test["p"], alpha))
        out["points"][name] = test
        checks[name] = test["holds"]
    out["hypotheses"] = {"H3": {
        "statement": "the arms' confidence differs significantly at the initial assessment and after each event, "
                     "higher in the arm whose map is easy at that point",
        "holds": bool(checks) and all(checks.values()), "checks": checks}}
    return out
