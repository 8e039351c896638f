"""Experiment 2: does ET-GOA's confidence follow changes in task difficulty?

Two arms (easy->hard->easy and hard->easy->hard), one goal, events at the spec's steps.
Per episode we take the initial assessment and the first assessment after each event (see
`traces.event_points`), and per step the confidence the agent reports (held between
assessments) for the figure. Both arms run on the same episode seeds.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

import numpy as np

from etgoa.experiments.common import (
    CSV_COLUMNS,
    SHIPPED,
    RunSettings,
    assessment_settings,
    csv_row,
    group_name,
    summarize,
)
from etgoa.experiments.maps import example_map
from etgoa.experiments.runner import EpisodeRunner, episode_seeds, tasks_for
from etgoa.experiments.stats import difficulty_stats
from etgoa.experiments.traces import (
    confidence_trace,
    event_points,
    event_steps,
    point_names,
)
from mission_specs import MissionSpec

DEFAULT_SPECS = [SHIPPED["experiment2_easy_hard_easy"], SHIPPED["experiment2_hard_easy_hard"]]
STRATEGY = "etgoa"


Settings = RunSettings  # Experiment 2 needs nothing beyond the common run settings


def phases_of(arm: str, n_events: int) -> list[str] | None:
    """'easy_hard_easy' -> ['easy', 'hard', 'easy']; None unless it names every phase."""
    ph = arm.split("_")
    return ph if len(ph) == n_events + 1 and set(ph) <= {"easy", "hard"} else None


def trace_stats(traces: Sequence[Sequence[float | None]]) -> dict:
    """Per step: mean, sd (ddof 0, as a band) and n over the episodes still running."""
    A = np.array([[np.nan if v is None else v for v in tr] for tr in traces], float).reshape(len(traces), -1)
    n = (~np.isnan(A)).sum(axis=0)
    with np.errstate(all="ignore"):
        mean = np.where(n > 0, np.nansum(A, axis=0) / np.maximum(n, 1), np.nan)
        var = np.where(n > 0, np.nansum((A - mean) ** 2, axis=0) / np.maximum(n, 1), np.nan)
    return {"mean": mean.tolist(), "std": np.sqrt(var).tolist(), "n": n.tolist()}


def run(specs: Sequence[MissionSpec], cfg: Settings) -> tuple[dict, list[dict]]:
    t0 = time.perf_counter()
    arms = [group_name(s) for s in specs]
    if len(specs) != 2 or len(set(arms)) != 2:
        raise ValueError(f"difficulty needs two specs for two different arms, got {arms}")
    events = event_steps(specs[0])
    if event_steps(specs[1]) != events:
        raise ValueError(f"the arms' events fire at different steps: {events} vs {event_steps(specs[1])}")
    names = point_names(len(events))
    seeds = episode_seeds(cfg.seed, cfg.episodes)
    groups = [(i, STRATEGY) for i in range(len(specs))]
    with EpisodeRunner(specs, cfg.transport, cfg.jobs, cfg.progress, cfg.scheduler) as runner:
        ran_on = runner.describe()
        recs = runner.run(tasks_for(groups, seeds), "experiment 2")

    out_arms, points, points_settled, phases, rows = {}, {}, {}, {}, []
    for i, (arm, spec) in enumerate(zip(arms, specs)):
        chunk = recs[i * len(seeds): (i + 1) * len(seeds)]
        pts = [event_points(r["records"], events) for r in chunk]
        conf = {p: [None if e[p] is None else e[p]["confidence"] for e in pts] for p in names}
        starts = dict(zip(names, [0] + events))
        ended = {p: [e[p] is None and r["steps"] < starts[p] for r, e in zip(chunk, pts)] for p in names}
        # sensitivity: an episode that ended before the event has a known outcome (broken 0, delivered 1)
        settled = {p: [c if c is not None else (float(bool(r["delivered"])) if gone else None)
                       for c, r, gone in zip(conf[p], chunk, ended[p])] for p in names}
        missing = {p: {"ended_before_event": sum(ended[p]),
                       "no_assessment_in_window": sum(c is None and not g for c, g in zip(conf[p], ended[p]))}
                   for p in names}
        steps = {p: [None if e[p] is None else e[p]["step"] for e in pts] for p in names}
        length = spec.episode.steps + 1
        trace = trace_stats([confidence_trace(r["records"], r["steps"], length) for r in chunk])
        points[arm] = conf
        points_settled[arm] = settled
        phases[arm] = phases_of(arm, len(events))
        out_arms[arm] = {"confidence": conf, "assessment_steps": steps,
                         "n": {p: sum(v is not None for v in conf[p]) for p in names}, "missing": missing,
                         "confidence_settled": settled,
                         "phases": phases[arm], "trace": trace, **summarize(chunk)}
        for e, (r, pt) in enumerate(zip(chunk, pts)):
            row = csv_row(arm, e, r)
            for p in names:
                row[f"confidence_{p}"] = None if pt[p] is None else round(pt[p]["confidence"], 6)
                row[f"step_{p}"] = None if pt[p] is None else pt[p]["step"]
            rows.append(row)
    results = {
        "experiment": "difficulty", "episodes": cfg.episodes, "seed": cfg.seed,
        "transport": cfg.transport, "jobs": cfg.jobs, "strategy": STRATEGY,
        "specs": {arm: s.path for arm, s in zip(arms, specs)},
        "rollouts": {arm: s.assessment.rollouts for arm, s in zip(arms, specs)},
        "assessment_settings": assessment_settings(specs),
        "events": events, "points": names, "episode_seeds": seeds,
        "arms": out_arms,
        "stats": difficulty_stats(points, phases),
        "stats_settled": difficulty_stats(points_settled, phases),
        "timing": {"executor": ran_on, "experiment_s": round(time.perf_counter() - t0, 3)},
    }
    return results, rows


def csv_columns(results: dict) -> list[str]:
    return CSV_COLUMNS + [f"{k}_{p}" for p in results["points"] for k in ("confidence", "step")]


def map_figure(specs: Sequence[MissionSpec], seed: int, out: Path) -> list[str]:
    """Fig. 1 for both arms (the episode of `seed`, the run's first): needs no results, so it can be drawn
    while the episodes run."""
    from etgoa.experiments import figures  # matplotlib: a second of imports no worker waits for

    return figures.file_names([figures.example_maps([example_map(s, seed, STRATEGY) for s in specs], out / "map.png")])


def result_figures(results: dict, out: Path) -> list[str]:
    """Fig. 3, confidence over time per arm."""
    from etgoa.experiments import figures

    traces = {arm: a["trace"] for arm, a in results["arms"].items()}
    return figures.file_names([figures.confidence(traces, results["events"], out / "confidence.png")])
