"""`etgoa experiment calibration`: run the in-mission calibration experiment, write results, figure, report.

    etgoa experiment calibration --specs SPEC... --episodes N --seed S --at 0,15,25,35 --jobs J --out DIR

DIR/results.json holds every record ({spec, episode, at, goal, predicted, delivered}) and per spec
and k: n, ECE, Brier, mean predicted, observed, Spiegelhalter z, episodes that ended before k;
DIR/calibration.csv the records; DIR/reliability-<spec>.png/.svg one reliability diagram per
spec (a curve per k); DIR/report.md the tables.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Sequence


from etgoa.experiments import same_information, verdicts
from etgoa.experiments.common import assessment_settings
from etgoa.experiments.in_mission import at_strategy, summarize
from etgoa.experiments.runner import EpisodeRunner, episode_seeds, tasks_for
from mission_specs import MissionSpec

CSV_COLUMNS = ["spec", "episode", "seed", "at", "goal", "predicted", "raw_predicted", "confidence", "delivered", "dust_steps",
               "map_contradicted", "refuted", "unmapped_seen", "received"]
TARGET_ECE = verdicts.TARGET_ECE
TARGET_Z = verdicts.TARGET_Z


def spec_name(spec: MissionSpec) -> str:
    return Path(spec.path).stem


def run(specs: Sequence[MissionSpec], episodes: int, seed: int, at: Sequence[int], jobs: int = 1,
        progress: bool = True, scheduler: str | None = None) -> tuple[dict, list[dict]]:
    seeds = episode_seeds(seed, episodes)
    names = [spec_name(s) for s in specs]
    tasks = tasks_for([(i, at_strategy(at)) for i in range(len(specs))], seeds)
    t0 = time.perf_counter()
    with EpisodeRunner(specs, "in_mission", jobs, progress, scheduler) as runner:
        recs = runner.run(tasks, "calibration")
        ran_on = runner.describe()
    wall = time.perf_counter() - t0
    per_spec: dict[str, list[dict]] = {n: [] for n in names}
    rows = []
    for task, rec in zip(tasks, recs):
        name = names[task.spec]
        per_spec[name].append(rec)
        for r in rec["records"]:
            rows.append({"spec": name, "episode": task.episode, "seed": task.seed, **r})
    results = {
        "experiment": "calibration", "seed": seed, "episodes": episodes, "at": list(at), "jobs": jobs,
        "settings": assessment_settings(specs),
        "records": [{k: r[k] for k in ("spec", "episode", "at", "goal", "predicted", "raw_predicted", "delivered",
                                              "dust_steps", "map_contradicted", "refuted", "unmapped_seen",
                                              "received")} for r in rows],
        "summary": summarize(names, at, per_spec),
        "same_information": same_information.same_information(rows),
        "timing": {"executor": ran_on, "experiment_s": round(wall, 3)},
    }
    return results, rows


def reliability_figure(name: str, by_k: dict, path_stem: Path) -> list[str]:
    """One reliability diagram per spec, a panel per k (figures.reliability_by_k_figure)."""
    from etgoa.experiments.figures import reliability_by_k_figure, save_figure  # matplotlib: not before the run

    save_figure(reliability_by_k_figure(name, by_k), path_stem.with_suffix(".png"))
    return [path_stem.with_suffix(".png").name, path_stem.with_suffix(".svg").name]


def write_figures(results: dict, out: Path) -> list[str]:
    made = []
    for name, by_k in results["summary"].items():
        made += reliability_figure(name, by_k, out / f"reliability-{name}")
    return made


def _f(x, fmt="{:.3f}") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def report_summary(results: dict) -> list[str]:
    """The report's first section: per spec, where the targets held and each miss with its noise."""
    found = verdicts.calibration_experiment_verdicts(results)
    held, missed = sum(v.held for v in found), [v for v in found if not v.held]
    noise = sum(v.within_noise is True for v in missed)
    head = f"Targets ECE <= {TARGET_ECE} and |z| < {TARGET_Z:g} per spec and k: {held} of {len(found)} held."
    if missed:
        head += " " + verdicts.missed_count(len(missed), noise, f"|z| < {verdicts.NOISE_Z:g} and an ECE that a "
                                            "perfectly calibrated agent shows at that n in 95 % of runs")
    return ["## Summary", "", head, "", *verdicts.grouped_lines(found, lambda v: v.name.split(" k = ")[0]), ""]


def report(results: dict) -> str:
    lines = [f"# Calibration in mission: seed {results['seed']}, {results['episodes']} episodes per spec", "",
             *report_summary(results), "## Setup", "",
             f"Settings: {results['settings']}.", "",
             "At each step k the agent (a copy, so the episode runs on undisturbed) makes a forced assessment; its",
             "chosen goal's predicted probability of delivery is recorded, then the world drives that goal to the end",
             "with no re-planning. ECE over 10 equal bins; Spiegelhalter z (|z| >= 3: miscalibrated);",
             f"targets ECE <= {TARGET_ECE} and |z| < {TARGET_Z:g}. Episodes that ended before k are not counted.", "",
             "| spec | k | n | ended before | mean predicted | observed | ECE | Brier | z | target |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    found = {v.name: v for v in verdicts.calibration_experiment_verdicts(results)}
    for name, by_k in results["summary"].items():
        for k, s in by_k.items():
            lines.append(f"| {name} | {k} | {s['n']} | {s['ended_before']} | {_f(s['mean_predicted'])} | "
                         f"{_f(s['observed'])} | {_f(s['ece'])} | {_f(s['brier'])} | "
                         f"{_f(s['spiegelhalter_z'], '{:+.2f}')} | {verdicts.noise_word(found[f'{name} k = {k}'])} |")
    lines += ["", "## What the agent had seen when asked", "",
              "The same records split by whether the sensor had contradicted the a-priori map by k (a refuted "
              "or vanished hazard, or one no map had) and whether the rover had spent a step in dust: where it "
              "had seen nothing, a wrong model cannot have been noticed yet.", "",
              "| spec | k | split | n | mean predicted | observed | ECE | z |", "|---|---|---|---|---|---|---|---|"]
    for name, by_k in results["summary"].items():
        for k, s in by_k.items():
            for split, v in s.get("by_evidence", {}).items():
                if v["n"]:
                    lines.append(f"| {name} | {k} | {split} | {v['n']} | {_f(v['mean_predicted'])} | "
                                 f"{_f(v['observed'])} | {_f(v['ece'])} | {_f(v['spiegelhalter_z'], '{:+.2f}')} |")
    lines += same_information.report_lines(results.get("same_information", []))
    lines += ["", f"Wall time {results['timing']['experiment_s']:.0f} s with {results['jobs']} jobs."]
    return "\n".join(lines) + "\n"


def summary_lines(results: dict) -> list[str]:
    lines = [f"Calibration in mission: {results['episodes']} episodes per spec, seed {results['seed']}"]
    for name, by_k in results["summary"].items():
        parts = [f"k={k} ECE {_f(s['ece'])} z {_f(s['spiegelhalter_z'], '{:+.1f}')} (n {s['n']})"
                 for k, s in by_k.items()]
        lines.append(f"  {name:26s} " + "  ".join(parts))
    return lines
