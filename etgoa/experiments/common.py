"""What both experiments share: spec loading with overrides, per-strategy summaries, CSV rows."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

import mission_specs
from mission_specs import MissionSpec, load_spec

SHIPPED = mission_specs.shipped()  # name -> path of the specs installed with the package

STRATEGY_LABELS = {"random": "random", "goa": "GOA", "etgoa": "ET-GOA", "periodic": "periodic"}
CSV_COLUMNS = ["group", "strategy", "episode", "seed", "delivered", "broken", "steps", "hits", "goal",
               "assessments", "trigger_steps", "triggers", "compute_ms", "wall_ms", "initial_success_probability"]


@dataclass
class RunSettings:
    """What every experiment run takes from the command line."""

    episodes: int
    seed: int = 0
    jobs: int = 1
    transport: str = "inprocess"
    progress: bool = True
    scheduler: str | None = None  # a Dask scheduler's address, or "local" (executors.py)


def load_specs(paths: Sequence[str | Path], rollouts: int | None = None, si_method: str | None = None,
               mapping: str | None = None, belief: str | None = None,
               predictive: str | None = None, trigger: str | None = None, prior: str | None = None) -> list[MissionSpec]:
    """The specs, with the command line's overrides (e.g. the paper's reproduction: `belief="certain"`,
    or the authors' 25 rollouts + Gaussian SI; `prior`: another prior file than the specs' own)."""
    from mission_specs.priors import with_prior

    specs = [with_prior(load_spec(mission_specs.resolve(p)), prior) for p in paths]
    changes = {k: v for k, v in (("rollouts", rollouts), ("si_method", si_method), ("mapping", mapping),
                                 ("predictive", predictive), ("trigger", trigger)) if v}
    if changes:
        specs = [replace(s, assessment=replace(s.assessment, **changes)) for s in specs]
    if belief:
        specs = [replace(s, belief=replace(s.belief, kind=belief)) for s in specs]
    return specs


def assessment_settings(specs: Sequence[MissionSpec]) -> str:
    """One line for reports: how the specs assess (SI method, delta, mapping)."""
    kinds = sorted({f"belief {s.belief.kind}, SI {s.assessment.si_method} on the {s.assessment.predictive} predictive, "
                    f"trigger {s.assessment.trigger}, outlook {s.assessment.outlook}, "
                    f"delta {', '.join(f'{m} {d:g}' for m, d in s.assessment.delta.items())}"
                    f", mapping {s.assessment.mapping}"
                    + (f", prior {Path(s.belief.prior_path).name}" if s.belief.prior_path else "") for s in specs})
    return "; ".join(kinds)


def group_name(spec: MissionSpec) -> str:
    """The environment (Experiment 1) or arm (Experiment 2) a spec stands for."""
    return spec.experiment.condition or Path(spec.path).stem


def summarize(records: Sequence[dict]) -> dict:
    """Per-strategy totals over its episodes (compute_ms is the assessments' time per episode)."""
    n = len(records)
    arr = lambda key: np.array([float(r[key]) for r in records]) if n else np.zeros(0)
    assessments = arr("assessments")
    compute = arr("compute_ms")
    triggers = Counter(a["trigger"] for r in records for a in r["records"])
    return {
        "deliveries": int(sum(bool(r["delivered"]) for r in records)),
        "episodes": n,
        "delivery_rate": float(np.mean([bool(r["delivered"]) for r in records])) if n else None,
        "broken": int(sum(bool(r["broken"]) for r in records)),
        "steps_mean": float(arr("steps").mean()) if n else None,
        "assessments_mean": float(assessments.mean()) if n else None,
        "assessments_sd": float(assessments.std(ddof=1)) if n > 1 else None,
        "compute_ms_mean": float(compute.mean()) if n else None,
        "compute_ms_per_assessment": float(compute.sum() / assessments.sum()) if n and assessments.sum() else None,
        "wall_ms_mean": float(arr("wall_ms").mean()) if n and "wall_ms" in records[0] else None,
        "triggers": dict(sorted(triggers.items())),
    }


def csv_row(group: str, episode: int, rec: dict) -> dict:
    row = {k: rec.get(k) for k in CSV_COLUMNS}
    row.update(group=group, episode=episode, delivered=int(bool(rec["delivered"])), broken=int(bool(rec["broken"])),
               trigger_steps=" ".join(str(s) for s in rec["trigger_steps"]),
               triggers=" ".join(a["trigger"] for a in rec["records"]))
    return row
