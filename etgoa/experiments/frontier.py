"""The compute frontier: deliveries against the CPU an agent spends deciding when to re-assess and
re-assessing, per episode, over the settings that trade one for the other.

    ET-GOA, evidence trigger (as shipped), over its thresholds delta (fires at evidence 1 / delta)
    ET-GOA, the paper's SI trigger (SI <= delta), over the same kind of sweep
    periodic re-assessment every P steps
    GOA: one assessment at t = 0, the anchor at the least compute

Everything else is the spec's: the belief, the predictive and the outlook (on as shipped, so the
ET-GOA points also re-assess when the agreeing rollouts' outlook falls). Every point runs on the
same episode seeds (the paired design), so two points differ only by their setting.

The CPU of an episode is process CPU (time.process_time, which counts every thread of the
process and no time spent waiting for the CPU), measured inside the episode: the assessments'
(AssessmentRecord.cpu_ms) plus watching for a trigger at every step (EtGoaCore.watch_cpu_ms: the
SIs, the trigger's update, the outlook, absorbing the step into a conditioned predictive). It does
not depend on the executor or on what else the machine runs, except through cache and clock effects.
The core computes the SIs for every strategy (they are reported with each decision), so periodic and
GOA pay for watching too; the report gives the assessments alone beside the total.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from etgoa.experiments.common import RunSettings, group_name
from etgoa.experiments.runner import EpisodeRunner, Task, episode_seeds
from etgoa.experiments.stats import ALPHA, mcnemar, significant, wilson
from mission_specs import MissionSpec

EVIDENCE_DELTAS = (0.002, 0.01, 0.05, 0.2, 0.5)  # evidence 500 (rare) .. 2 (about every surprising step)
SI_DELTAS = (0.002, 0.01, 0.05, 0.2)  # the per-step threshold fires on about a delta share of steps
PERIODS = (5, 10, 20, 40)
SHIPPED_DELTA = 0.05  # the shipped specs' delta: the reference point
DEFAULT_SEED = 7001  # the shipped population's test run seed: nothing was fitted or chosen on it
BOOTSTRAP, BOOTSTRAP_SEED = 2000, 17  # fixed: a report is a function of its records

CSV_COLUMNS = ["point", "spec", "episode", "seed", "delivered", "broken", "steps", "assessments", "cpu_ms",
               "assess_cpu_ms", "watch_cpu_ms", "core_cpu_ms", "compute_ms", "wall_ms", "triggers"]


@dataclass(frozen=True)
class Point:
    """One setting of the sweep: a strategy and the [assessment] fields it changes."""

    name: str  # "evidence 0.05", "si 0.2", "periodic 10", "goa"
    family: str  # evidence | si | periodic | goa
    strategy: str
    changes: tuple = ()  # (field, value) pairs for the spec's [assessment]

    def apply(self, spec: MissionSpec) -> MissionSpec:
        changes = {k: ({m: v for m in spec.assessment.delta} if k == "delta" else v) for k, v in self.changes}
        return replace(spec, assessment=replace(spec.assessment, **changes)) if changes else spec


def points(evidence: Sequence[float] = EVIDENCE_DELTAS, si: Sequence[float] = SI_DELTAS,
           periods: Sequence[int] = PERIODS, goa: bool = True) -> list[Point]:
    """The sweep's settings; a delta is set on every monitored marginal alike."""
    out = [Point(f"evidence {d:g}", "evidence", "etgoa", (("trigger", "evidence"), ("delta", d))) for d in evidence]
    out += [Point(f"si {d:g}", "si", "etgoa", (("trigger", "si"), ("delta", d))) for d in si]
    out += [Point(f"periodic {p}", "periodic", "periodic", (("period", p),)) for p in periods]
    return out + ([Point("goa", "goa", "goa")] if goa else [])


REFERENCE = points([SHIPPED_DELTA], [], [], False)[0].name  # the shipped ET-GOA


@dataclass
class Settings(RunSettings):
    seed: int = DEFAULT_SEED
    points: list[Point] = field(default_factory=points)
    weights: Sequence[float] | None = None  # per spec, pooled by these (a population's); None: equal


def episode_cpu_ms(rec: dict) -> float:
    """Process CPU of deciding when to re-assess and re-assessing, in one episode."""
    return float(rec["assess_cpu_ms"]) + float(rec["watch_cpu_ms"])


def run(specs: Sequence[MissionSpec], cfg: Settings) -> tuple[dict, list[dict]]:
    """Every point on every spec over the same episode seeds; returns (results, per-episode CSV rows)."""
    t_start = time.perf_counter()
    names = [group_name(s) for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"two specs share a name: {names}")
    if len({p.name for p in cfg.points}) != len(cfg.points):
        raise ValueError("two points of the sweep share a setting")
    if REFERENCE not in {p.name for p in cfg.points}:
        raise ValueError(f"the sweep must hold the shipped setting {REFERENCE!r}, "
                         "the reference of the paired differences")
    weights = np.ones(len(specs)) if cfg.weights is None else np.asarray(cfg.weights, float)
    weights = weights / weights.sum()
    seeds = episode_seeds(cfg.seed, cfg.episodes)
    variants = [p.apply(s) for p in cfg.points for s in specs]  # index: point * len(specs) + spec
    groups = [(i * len(specs) + j, p.strategy) for i, p in enumerate(cfg.points) for j in range(len(specs))]
    with EpisodeRunner(variants, cfg.transport, cfg.jobs, cfg.progress, cfg.scheduler) as runner:
        ran_on = runner.describe()
        recs = runner.run(interleaved(groups, seeds), "frontier")
    missing = [k for k in ("assess_cpu_ms", "watch_cpu_ms") if k not in recs[0]]
    if missing:
        raise ValueError(f"the {cfg.transport} transport does not measure {', '.join(missing)}: run in-process")

    by_point: dict[str, list[list[dict]]] = {}  # point -> spec -> records in seed order
    rows = []
    for i, p in enumerate(cfg.points):
        per_spec = []
        for j, name in enumerate(names):
            g = i * len(specs) + j
            chunk = recs[g:: len(groups)]  # interleaved: episode e of group g is task e * groups + g
            per_spec.append(chunk)
            rows += [_row(p.name, name, e, r) for e, r in enumerate(chunk)]
        by_point[p.name] = per_spec
    results = {
        "experiment": "frontier", "episodes": cfg.episodes, "seed": cfg.seed, "transport": cfg.transport,
        "jobs": cfg.jobs, "specs": {name: s.path for name, s in zip(names, specs)},
        "weights": dict(zip(names, weights.tolist())),
        "assessment": {name: _assessment(s) for name, s in zip(names, specs)},
        "reference": REFERENCE, "episode_seeds": seeds, "cpu_clock": "time.process_time", "bootstrap": BOOTSTRAP,
        "points": frontier_stats(cfg.points, by_point, weights),
        "timing": {"executor": ran_on, "experiment_s": round(time.perf_counter() - t_start, 3)},
    }
    results["pareto"] = pareto([p.name for p in cfg.points], results["points"])
    return results, rows


def interleaved(groups: Sequence[tuple[int, str]], seeds: Sequence[int]) -> list[Task]:
    """Episode by episode, every setting of an episode back to back: the machine's speed drifts (and
    the CPU an episode takes with it, through the clock rate and the caches others share), so each
    setting must meet the same drift rather than a time slot of its own."""
    return [Task(spec, strat, i, seed) for i, seed in enumerate(seeds) for spec, strat in groups]


def _assessment(spec: MissionSpec) -> dict:
    a = spec.assessment
    return {"belief": spec.belief.kind, "predictive": a.predictive, "outlook": a.outlook, "trigger": a.trigger,
            "delta": dict(a.delta), "rollouts": a.rollouts, "horizon": a.horizon, "period": a.period}


def _row(point: str, spec: str, episode: int, rec: dict) -> dict:
    row = {k: rec.get(k) for k in CSV_COLUMNS}
    row.update(point=point, spec=spec, episode=episode, delivered=int(bool(rec["delivered"])),
               broken=int(bool(rec["broken"])), cpu_ms=round(episode_cpu_ms(rec), 3),
               triggers=" ".join(a["trigger"] for a in rec["records"]))
    return row


# ---- statistics: pooled means with stratified, paired bootstrap intervals -------------------------

def _matrix(per_spec: Sequence[Sequence[dict]], value) -> np.ndarray:
    """specs x episodes of one per-episode value."""
    return np.array([[value(r) for r in chunk] for chunk in per_spec], float)


def _resamples(specs: int, n: int) -> np.ndarray:
    """Bootstrap episode indices, specs x draws x n: the same draws for every point (paired), drawn
    within each spec (stratified, so each keeps its weight)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    return rng.integers(0, n, size=(specs, BOOTSTRAP, n))


def _pooled(m: np.ndarray, w: np.ndarray) -> float:
    return float((w * m.mean(axis=1)).sum())


def _boot(m: np.ndarray, w: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The pooled mean under each bootstrap draw."""
    per_spec = np.stack([m[j][idx[j]].mean(axis=1) for j in range(len(m))])  # specs x draws
    return (w[:, None] * per_spec).sum(axis=0)


def _ci(draws: np.ndarray) -> list[float]:
    lo, hi = np.quantile(draws, [0.025, 0.975])
    return [float(lo), float(hi)]


VALUES = {
    "delivered": lambda r: float(bool(r["delivered"])),
    "cpu_ms": episode_cpu_ms,
    "assess_cpu_ms": lambda r: float(r["assess_cpu_ms"]),
    "watch_cpu_ms": lambda r: float(r["watch_cpu_ms"]),
    "core_cpu_ms": lambda r: float(r["core_cpu_ms"]),
    "assessments": lambda r: float(r["assessments"]),
    "compute_ms": lambda r: float(r["compute_ms"]),
}


def frontier_stats(pts: Sequence[Point], by_point: dict, w: np.ndarray) -> dict:
    """Per point: pooled means with 95 % intervals, and the paired differences against REFERENCE."""
    n = len(next(iter(by_point.values()))[0])
    idx = _resamples(len(w), n)
    mats = {p.name: {k: _matrix(by_point[p.name], f) for k, f in VALUES.items()} for p in pts}
    boots = {p.name: {k: _boot(m, w, idx) for k, m in mats[p.name].items() if k in ("delivered", "cpu_ms",
                                                                                     "assess_cpu_ms")} for p in pts}
    ref_m, ref_b = mats[REFERENCE], boots[REFERENCE]
    out = {}
    for p in pts:
        m, b = mats[p.name], boots[p.name]
        deliveries = int(m["delivered"].sum())
        s = {"family": p.family, "strategy": p.strategy, "changes": dict(p.changes),
             "episodes": int(m["delivered"].size),
             "deliveries": deliveries, "delivery_rate": _pooled(m["delivered"], w),
             "delivery_ci": _ci(b["delivered"])}
        if len(w) == 1:  # one spec: the proportion's own interval too
            s["delivery_wilson"] = [float(x) for x in wilson(deliveries, m["delivered"].size)]
        for k in ("cpu_ms", "assess_cpu_ms", "watch_cpu_ms", "core_cpu_ms", "assessments", "compute_ms"):
            s[f"{k}_mean"] = _pooled(m[k], w)
        s["cpu_ms_ci"], s["assess_cpu_ms_ci"] = _ci(b["cpu_ms"]), _ci(b["assess_cpu_ms"])
        s["assess_cpu_ms_per_assessment"] = float(m["assess_cpu_ms"].sum() / m["assessments"].sum())
        s["triggers"] = _triggers(by_point[p.name])
        if p.name != REFERENCE:
            s["against_reference"] = _paired(m, b, ref_m, ref_b, w)
        out[p.name] = s
    return out


def _triggers(per_spec) -> dict:
    counts: dict[str, int] = {}
    for chunk in per_spec:
        for r in chunk:
            for a in r["records"]:
                counts[a["trigger"]] = counts.get(a["trigger"], 0) + 1
    return dict(sorted(counts.items()))


def _paired(m, b, ref_m, ref_b, w) -> dict:
    """This point minus (deliveries) or over (CPU) the reference, on the same episodes."""
    test = mcnemar(m["delivered"].ravel(), ref_m["delivered"].ravel())  # exact when the specs weigh alike
    ratio = _pooled(m["cpu_ms"], w) / _pooled(ref_m["cpu_ms"], w)
    return {"delivery_diff": _pooled(m["delivered"], w) - _pooled(ref_m["delivered"], w),
            "delivery_diff_ci": _ci(b["delivered"] - ref_b["delivered"]),
            "mcnemar": test, "equal_weights": bool(np.allclose(w, w[0])),
            "cpu_ratio": ratio, "cpu_ratio_ci": _ci(b["cpu_ms"] / ref_b["cpu_ms"]),
            "assess_cpu_ratio": _pooled(m["assess_cpu_ms"], w) / _pooled(ref_m["assess_cpu_ms"], w),
            "assess_cpu_ratio_ci": _ci(b["assess_cpu_ms"] / ref_b["assess_cpu_ms"]),
            "core_cpu_ratio": _pooled(m["core_cpu_ms"], w) / _pooled(ref_m["core_cpu_ms"], w),
            "assessments_ratio": _pooled(m["assessments"], w) / _pooled(ref_m["assessments"], w)}


def pareto(names: Sequence[str], stats: dict, cpu: str = "cpu_ms_mean") -> list[str]:
    """The points no other point beats on both axes (by the means): in order of CPU."""
    def beaten(a: str) -> bool:
        sa = stats[a]
        return any(stats[b][cpu] <= sa[cpu] and stats[b]["delivery_rate"] >= sa["delivery_rate"]
                   and (stats[b][cpu] < sa[cpu] or stats[b]["delivery_rate"] > sa["delivery_rate"])
                   for b in names if b != a)
    return sorted((a for a in names if not beaten(a)), key=lambda a: stats[a][cpu])


def fewer_beyond_noise(c: dict, alpha: float = ALPHA) -> bool:
    """Whether a point delivers significantly less often than the reference (McNemar)."""
    return c["delivery_diff"] < 0 and significant(c["mcnemar"]["p"], alpha)


def more_beyond_noise(c: dict, alpha: float = ALPHA) -> bool:
    return c["delivery_diff"] > 0 and significant(c["mcnemar"]["p"], alpha)
