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

import numpy as np

from etgoa.experiments import same_information
from etgoa.experiments.common import assessment_settings
from etgoa.experiments.figures import new_figure, wilson
from etgoa.experiments.in_mission import at_strategy, summarize
from etgoa.experiments.runner import EpisodeRunner, episode_seeds, tasks_for
from mission_specs import MissionSpec

CSV_COLUMNS = ["spec", "episode", "seed", "at", "goal", "predicted", "confidence", "delivered", "dust_steps",
               "map_contradicted", "refuted", "unmapped_seen", "received"]
TARGET_ECE = 0.05
TARGET_Z = 3.0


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
        "records": [{k: r[k] for k in ("spec", "episode", "at", "goal", "predicted", "delivered",
                                              "dust_steps", "map_contradicted", "refuted", "unmapped_seen",
                                              "received")} for r in rows],
        "summary": summarize(names, at, per_spec),
        "same_information": same_information.same_information(rows),
        "timing": {"executor": ran_on, "experiment_s": round(wall, 3)},
    }
    return results, rows


def reliability_figure(name: str, by_k: dict, path_stem: Path) -> list[str]:
    """One reliability diagram per spec: observed against predicted per bin, one curve per k."""
    fig = new_figure(5.6, 5.2)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], color="k", ls="--", lw=1, label="perfect calibration")
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    for j, (k, s) in enumerate(by_k.items()):
        rows = [r for r in s["table"] if r["n"]]
        if not rows:
            continue
        xs = np.array([r["predicted"] for r in rows])
        ys = np.array([r["observed"] for r in rows])
        ci = np.array([wilson(round(r["observed"] * r["n"]), r["n"]) for r in rows]).reshape(-1, 2)
        yerr = np.clip(np.vstack([ys - ci[:, 0], ci[:, 1] - ys]), 0, None)
        ece = "n/a" if s["ece"] is None or math.isnan(s["ece"]) else f"{s['ece']:.3f}"
        ax.errorbar(xs + 0.006 * (j - 1.5), ys, yerr=yerr, fmt="o-", ms=4, capsize=2, color=colors[j % len(colors)],
                    label=f"k = {k}: ECE {ece}, n {s['n']}")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.08)
    ax.set_aspect("equal")
    ax.set_xlabel("predicted probability of delivery (bin mean)")
    ax.set_ylabel("delivered (fraction, 95 % Wilson interval)")
    ax.set_title(f"{name}: asked at step k, then committed", fontsize=9)
    ax.legend(loc="upper left", fontsize=7, frameon=True)
    fig.tight_layout()
    made = []
    for ext in ("png", "svg"):
        p = path_stem.with_suffix(f".{ext}")
        fig.savefig(p)
        made.append(p.name)
    return made


def write_figures(results: dict, out: Path) -> list[str]:
    made = []
    for name, by_k in results["summary"].items():
        made += reliability_figure(name, by_k, out / f"reliability-{name}")
    return made


def _f(x, fmt="{:.3f}") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def report(results: dict) -> str:
    lines = [f"# Calibration in mission: seed {results['seed']}, {results['episodes']} episodes per spec", "",
             f"Settings: {results['settings']}.", "",
             "At each step k the agent (a copy, so the episode runs on undisturbed) makes a forced assessment; its",
             "chosen goal's predicted probability of delivery is recorded, then the world drives that goal to the end",
             "with no re-planning. ECE over 10 equal bins; Spiegelhalter z (|z| >= 3: miscalibrated);",
             f"targets ECE <= {TARGET_ECE} and |z| < {TARGET_Z:g}. Episodes that ended before k are not counted.", "",
             "| spec | k | n | ended before | mean predicted | observed | ECE | Brier | z | target |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, by_k in results["summary"].items():
        for k, s in by_k.items():
            ok = (s["ece"] is not None and s["ece"] <= TARGET_ECE and s["spiegelhalter_z"] is not None
                  and abs(s["spiegelhalter_z"]) < TARGET_Z)
            lines.append(f"| {name} | {k} | {s['n']} | {s['ended_before']} | {_f(s['mean_predicted'])} | "
                         f"{_f(s['observed'])} | {_f(s['ece'])} | {_f(s['brier'])} | "
                         f"{_f(s['spiegelhalter_z'], '{:+.2f}')} | {'met' if ok else 'MISSED'} |")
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
