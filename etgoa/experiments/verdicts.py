"""The summary every report.md starts with: one verdict per hypothesis or target, and whether a miss
is within the noise of its n.

A target that was missed is *within noise* when the data do not exclude it: its z (the test's own
statistic, or the difference over its standard error) is under NOISE_Z in size, or its 95 %
interval still includes the target. Such a miss says "not shown at this n", not "refuted"; a miss
beyond noise is one the data contradict (a difference significantly the wrong way, a
calibration z of 3). Pure functions of the results dicts the experiments write (results.json).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

NOISE_Z = 2.0
Z95 = 1.96
NULL_DRAWS = 4000  # calibrated agents simulated for the ECE a calibrated agent shows at this n
NULL_SEED = 20  # fixed: a report is a function of its results
NOISE_WORDS = {True: "within noise", False: "beyond noise", None: "not testable"}  # by Verdict.within_noise


@dataclass
class Verdict:
    name: str  # "H1", "static ECE", "experiment1_static k = 0"
    held: bool
    evidence: str  # the numbers the verdict stands on
    within_noise: bool | None = None  # for a miss: could it be noise at this n (None: not testable)
    statement: str = ""

    def line(self) -> str:
        what = f" ({self.statement})" if self.statement else ""
        if self.held:
            return f"- **{self.name} held**{what}: {self.evidence}"
        noise = {True: "missed, within noise", False: "MISSED, beyond noise", None: "missed, not testable"}
        return f"- **{self.name} {noise[self.within_noise]}**{what}: {self.evidence}"


def summary(verdicts: Sequence[Verdict], note: str = "") -> list[str]:
    """The "## Summary" section: the count, then one line per verdict."""
    held = sum(v.held for v in verdicts)
    missed = [v for v in verdicts if not v.held]
    noise = sum(v.within_noise is True for v in missed)
    head = f"{held} of {len(verdicts)} held."
    if missed:
        head += f" {missed_count(len(missed), noise)}"
    out = ["## Summary", "", head, ""] + [v.line() for v in verdicts]
    return out + (["", note] if note else []) + [""]


def missed_count(missed: int, within: int, rule: str = "") -> str:
    """'2 missed: 1 within the noise of its n (...), 1 beyond it.'"""
    rule = rule or (f"|z| < {NOISE_Z:g} or the 95 % interval includes the target: not shown at this n, "
                    "not refuted")
    return f"{missed} missed: {within} within the noise of {'its' if within == 1 else 'their'} n ({rule}), " \
           f"{missed - within} beyond it."


def noise_word(v: Verdict) -> str:
    """A table cell: met / missed, within noise / MISSED, beyond noise."""
    if v.held:
        return "met"
    return {True: "missed, within noise", False: "MISSED, beyond noise", None: "missed, not testable"}[v.within_noise]


def signed(x: float | None, nd: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:+.{nd}f}"


# ---- differences of proportions (experiment 1's deliveries) ---------------------------------------

def proportion_difference(k_a: int, n_a: int, k_b: int, n_b: int) -> dict:
    """diff = p_a - p_b with its standard error, z and 95 % (Wald) interval; None where n is 0."""
    if not n_a or not n_b:
        return {"diff": None, "se": None, "z": None, "lo": None, "hi": None}
    pa, pb = k_a / n_a, k_b / n_b
    se = math.sqrt(pa * (1 - pa) / n_a + pb * (1 - pb) / n_b)
    diff = pa - pb
    z = diff / se if se > 0 else (0.0 if diff == 0 else math.copysign(math.inf, diff))
    return {"diff": diff, "se": se, "z": z, "lo": diff - Z95 * se, "hi": diff + Z95 * se}


def _interval(d: dict) -> str:
    return f"95 % CI {signed(d['lo'])}..{signed(d['hi'])}"


def check_verdict(name: str, kind: str, held: bool, d: dict, p: float | None) -> tuple[str, bool | None]:
    """(evidence text, within noise) of one hypothesis check: `kind` "greater" (a > b) or "same" (a ~ b)."""
    if d["diff"] is None:
        return f"{name}: no episodes", None
    p_text = "p n/a" if p is None else ("p < 1e-16" if p < 1e-16 else f"p {p:.3g}")
    text = f"{name}: diff {signed(d['diff'])} ({p_text}, z {signed(d['z'], 1)}, {_interval(d)})"
    if held:
        return text, None
    if kind == "greater":  # the target is any positive difference: excluded only by an interval below 0
        within = d["hi"] > 0 or abs(d["z"]) < NOISE_Z
    else:  # the target is no difference: within noise while the interval holds 0
        within = d["lo"] <= 0 <= d["hi"] or abs(d["z"]) < NOISE_Z
    return text, bool(within)


def performance_verdicts(res: Mapping) -> list[Verdict]:
    """H1 and H2 (experiment 1), ET-GOA against periodic, and the calibration target."""
    out = []
    envs = res["environments"]
    hyp_env = {"H1": "static", "H2": "dynamic"}
    for h, v in res["stats"]["hypotheses"].items():
        by_s = envs[hyp_env.get(h, "static")]
        texts, noise = [], []
        for name, c in v["checks"].items():
            a, b = (s.strip() for s in name.replace("~", ">").split(">"))
            kind = "same" if "~" in name else "greater"
            d = proportion_difference(by_s[a]["deliveries"], by_s[a]["episodes"], by_s[b]["deliveries"], by_s[b]["episodes"])
            text, within = check_verdict(name, kind, c["holds"], d, c.get("p"))
            texts.append(text + (" -> yes" if c["holds"] else f" -> no, {NOISE_WORDS[within]}"))
            if not c["holds"]:
                noise.append(within)
        within = None if not noise or None in noise else all(noise)
        out.append(Verdict(h, bool(v["holds"]), "; ".join(texts), within, v.get("statement", "")))
    for env, c in (res.get("against_periodic") or {}).items():
        out.append(periodic_verdict(env, c, envs[env]))
    if res.get("calibration"):
        out.append(calibration_verdict("calibration (GOA, static, t = 0)", res["calibration"]["table"],
                                       res["calibration"]["ece"], res["calibration"]["spiegelhalter_z"]))
    return out


def periodic_verdict(env: str, c: Mapping, by_s: Mapping) -> Verdict:
    """ET-GOA vs periodic: not fewer deliveries (McNemar) at at most half the assessments."""
    m, ratio = c["mcnemar"], c["ratio"]
    e, q = by_s["etgoa"], by_s["periodic"]
    se = None
    if ratio is not None and e["assessments_mean"] and q["assessments_mean"]:
        cv = lambda g: (g.get("assessments_sd") or 0.0) / g["assessments_mean"] / math.sqrt(max(g["episodes"], 1))  # noqa: E731
        se = ratio * math.sqrt(cv(e) ** 2 + cv(q) ** 2)  # delta method, the two means taken as independent
    z_ratio = (ratio - 0.5) / se if ratio is not None and se else None
    text = (f"deliveries {c['deliveries'][0]} vs {c['deliveries'][1]} (McNemar p {m['p']:.3g}), assessments "
            f"ratio {'n/a' if ratio is None else f'{ratio:.2f}'} (target <= 0.5"
            f"{'' if z_ratio is None else f', z {signed(z_ratio, 1)}'})")
    held = bool(c["not_fewer"] and c["at_most_half"])
    within = None
    if not held:
        fewer_beyond = not c["not_fewer"]  # fewer deliveries with McNemar p <= alpha: the data say so
        ratio_within = c["at_most_half"] or (z_ratio is not None and z_ratio < NOISE_Z)
        within = bool(not fewer_beyond and ratio_within)
    return Verdict(f"ET-GOA vs periodic, {env}", held, text, within,
                   "not fewer deliveries at at most half the assessments")


# ---- calibration: ECE and Spiegelhalter's z -------------------------------------------------------

TARGET_ECE, TARGET_Z = 0.05, 3.0


def calibrated_ece_95(table: Sequence[Mapping], draws: int = NULL_DRAWS, seed: int = NULL_SEED) -> float | None:
    """The 95th percentile of the ECE a perfectly calibrated agent shows with this table's bins:
    each bin's deliveries drawn Binomial(n_b, its mean reported probability). An ECE under it is
    within the noise of n (ten bins of ten episodes give an ECE near 0.1 from chance alone)."""
    rows = [(int(r["n"]), float(r["predicted"])) for r in table if r.get("n") and r.get("predicted") is not None]
    if not rows:
        return None
    n = np.array([r[0] for r in rows])
    p = np.clip(np.array([r[1] for r in rows]), 0.0, 1.0)
    rng = np.random.default_rng(seed)
    observed = rng.binomial(n, p, size=(draws, len(rows))) / n
    ece = (np.abs(observed - p) * n).sum(axis=1) / n.sum()
    return float(np.quantile(ece, 0.95))


def calibration_verdict(name: str, table: Sequence[Mapping], ece: float | None, z: float | None) -> Verdict:
    """Target ECE <= 0.05 and |z| < 3. A miss is within noise when |z| < 2 and the ECE is one a
    calibrated agent shows at this n (under `calibrated_ece_95`)."""
    n = sum(int(r.get("n") or 0) for r in table)
    floor = calibrated_ece_95(table)
    ece_ok = ece is not None and math.isfinite(ece) and ece <= TARGET_ECE
    z_ok = z is not None and abs(z) < TARGET_Z
    text = (f"ECE {'n/a' if ece is None else f'{ece:.3f}'} (target <= {TARGET_ECE}; a calibrated agent at n {n} "
            f"reaches {'n/a' if floor is None else f'{floor:.3f}'}, 95 %), z {signed(z)} (target |z| < {TARGET_Z:g})")
    if ece_ok and z_ok:
        return Verdict(name, True, text)
    if ece is None or z is None or floor is None:
        return Verdict(name, False, text, None)
    return Verdict(name, False, text, bool(abs(z) < NOISE_Z and ece <= max(floor, TARGET_ECE)))


def calibration_experiment_verdicts(results: Mapping) -> list[Verdict]:
    """One verdict per spec and k (calibration in mission)."""
    out = []
    for name, by_k in results["summary"].items():
        for k, s in by_k.items():
            out.append(calibration_verdict(f"{name} k = {k}", s["table"], s["ece"], s["spiegelhalter_z"]))
    return out


def grouped_lines(verdicts: Iterable[Verdict], group_of) -> list[str]:
    """Per group (a spec), one line: where it held, and each miss with its numbers and noise."""
    groups: dict[str, list[Verdict]] = {}
    for v in verdicts:
        groups.setdefault(group_of(v), []).append(v)
    lines = []
    for g, vs in groups.items():
        held = [v.name.split(" k = ")[-1] for v in vs if v.held]
        parts = [f"held at k = {', '.join(held)}" if held else "held nowhere"]
        for v in vs:
            if not v.held:
                parts.append(f"missed at k = {v.name.split(' k = ')[-1]}, **{NOISE_WORDS[v.within_noise]}** ({v.evidence})")
        lines.append(f"- **{g}**: " + "; ".join(parts))
    return lines


# ---- experiment 2: confidence differences at each point ------------------------------------------

def difficulty_verdicts(res: Mapping) -> list[Verdict]:
    """H3 as one verdict whose evidence is every point's Welch t; a miss is beyond noise only where
    a point's difference is significantly the wrong way (t of NOISE_Z or more against it)."""
    st = res["stats"]
    a, b = st["arms"]
    texts, noise = [], []
    for name, t in st["points"].items():
        if t["t"] is None:
            texts.append(f"{name}: not testable (n {t['n_a']} / {t['n_b']})")
            noise.append(None)
            continue
        diff = t["mean_a"] - t["mean_b"]
        p = t["p"]
        text = (f"{name}: {a} - {b} = {signed(diff, 3)}, Welch t {signed(t['t'])} "
                f"(p {'< 1e-16' if p is not None and p < 1e-16 else 'n/a' if p is None else f'{p:.3g}'}), "
                f"expected higher {t['expected_higher'] or '-'}")
        if t["holds"]:
            texts.append(text + " -> yes")
            continue
        wrong_way = not t["right_direction"] and t["expected_higher"] is not None
        within = not (wrong_way and abs(t["t"]) >= NOISE_Z)
        texts.append(text + f" -> no, {NOISE_WORDS[within]}")
        noise.append(within)
    h3 = st["hypotheses"]["H3"]
    within = None if not noise or None in noise else all(noise)
    return [Verdict("H3", bool(h3["holds"]), "; ".join(texts), within, h3.get("statement", ""))]
