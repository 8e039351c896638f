"""Experiment 1: deliveries of random, GOA, ET-GOA (and periodic) in a static and a dynamic world.

Every strategy and both environments run on the same episode seeds (the paired design;
the two shipped specs also share their map seed, so episode i starts from the same map in
both). Calibration reruns GOA in the static environment on more seeds: the t = 0 success
probability it reports against whether the rover delivered.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from etgoa.experiments.calibration import calibration
from etgoa.experiments.common import (
    SHIPPED,
    RunSettings,
    assessment_settings,
    csv_row,
    group_name,
    summarize,
)
from etgoa.experiments.maps import example_map
from etgoa.experiments.runner import EpisodeRunner, episode_seeds, tasks_for
from etgoa.experiments.stats import against_periodic, performance_stats
from mission_specs import MissionSpec

DEFAULT_SPECS = [SHIPPED["experiment1_static"], SHIPPED["experiment1_dynamic"]]
CALIBRATION_STRATEGY, CALIBRATION_ENV = "goa", "static"


@dataclass
class Settings(RunSettings):
    calibration_episodes: int = 1000
    bins: int = 10
    figures: bool = True


def run(specs: Sequence[MissionSpec], cfg: Settings) -> tuple[dict, list[dict]]:
    """Run Experiment 1; returns (results, per-episode CSV rows)."""
    t_start = time.perf_counter()
    envs = [group_name(s) for s in specs]
    if len(set(envs)) != len(envs):
        raise ValueError(f"two specs stand for the same environment: {envs}")
    seeds = episode_seeds(cfg.seed, cfg.episodes)
    groups = [(i, strat) for i, s in enumerate(specs) for strat in s.experiment.strategies]
    cal_spec = envs.index(CALIBRATION_ENV) if CALIBRATION_ENV in envs else None
    cal_n = cfg.calibration_episodes if cal_spec is not None else 0
    cal_seeds = episode_seeds(cfg.seed, cal_n)
    reuse = (cal_spec, CALIBRATION_STRATEGY) in groups
    extra = cal_seeds[cfg.episodes:] if reuse else cal_seeds  # the first N are the main run's episodes

    with EpisodeRunner(specs, cfg.transport, cfg.jobs, cfg.progress, cfg.scheduler) as runner:
        ran_on = runner.describe()
        recs = runner.run(tasks_for(groups, seeds), "experiment 1")
        t_main = time.perf_counter() - t_start
        t1 = time.perf_counter()
        cal_tasks = tasks_for([(cal_spec, CALIBRATION_STRATEGY)], extra) if cal_n and extra else []
        cal_recs = runner.run(cal_tasks, "calibration ") if cal_tasks else []
        t_cal = time.perf_counter() - t1

    by_group: dict[str, dict[str, list[dict]]] = {}
    rows = []
    for (i, strat), k in zip(groups, range(0, len(recs), len(seeds))):
        chunk = recs[k: k + len(seeds)]
        by_group.setdefault(envs[i], {})[strat] = chunk
        rows += [csv_row(envs[i], e, r) for e, r in enumerate(chunk)]

    environments = {}
    for env, by_strat in by_group.items():
        environments[env] = {}
        for strat, chunk in by_strat.items():
            s = summarize(chunk)
            s["delivered"] = [int(bool(r["delivered"])) for r in chunk]
            environments[env][strat] = s
    deliveries = {env: {s: v["delivered"] for s, v in by_s.items()} for env, by_s in environments.items()}
    results = {
        "experiment": "performance", "episodes": cfg.episodes, "seed": cfg.seed,
        "transport": cfg.transport, "jobs": cfg.jobs,
        "specs": {env: s.path for env, s in zip(envs, specs)},
        "rollouts": {env: s.assessment.rollouts for env, s in zip(envs, specs)},
        "assessment_settings": assessment_settings(specs),
        "episode_seeds": seeds,
        "environments": environments,
        "stats": performance_stats(deliveries),
        "against_periodic": against_periodic(environments),
    }
    if cal_n:
        main_goa = by_group[CALIBRATION_ENV].get(CALIBRATION_STRATEGY, []) if reuse else []
        cal_all = (main_goa + cal_recs)[:cal_n]
        pairs = [(r["initial_success_probability"], bool(r["delivered"])) for r in cal_all
                 if r["initial_success_probability"] is not None]
        cal = calibration([p for p, _ in pairs], [d for _, d in pairs], cfg.bins)
        cal.update(strategy=CALIBRATION_STRATEGY, environment=CALIBRATION_ENV,
                   rollouts=specs[cal_spec].assessment.rollouts,
                   seeds=f"episode_seed({cfg.seed}, i) for i < {cal_n}")
        results["calibration"] = cal
    results["calibration_main"] = {
        env: calibration([r["initial_success_probability"] for r in by_s[CALIBRATION_STRATEGY]
                          if r["initial_success_probability"] is not None],
                         [bool(r["delivered"]) for r in by_s[CALIBRATION_STRATEGY]
                          if r["initial_success_probability"] is not None], cfg.bins)
        for env, by_s in by_group.items() if CALIBRATION_STRATEGY in by_s}
    results["timing"] = {"executor": ran_on, "experiment_s": round(t_main, 3), "calibration_s": round(t_cal, 3),
                         "calibration_extra_episodes": len(cal_tasks)}
    return results, rows


def map_figure(specs: Sequence[MissionSpec], seed: int, out: Path) -> list[str]:
    """Fig. 1, the example map: the dynamic environment shows both maps (ET-GOA's episode of `seed`, the run's
    first). It needs no results, so it can be drawn while the episodes run."""
    from etgoa.experiments import figures  # matplotlib: a second of imports no worker waits for

    envs = [group_name(s) for s in specs]
    spec = specs[envs.index("dynamic")] if "dynamic" in envs else specs[0]
    return figures.file_names([figures.example_maps([example_map(spec, seed, "etgoa")], out / "map.png")])


def result_figures(results: dict, out: Path) -> list[str]:
    """Fig. 2, the deliveries, and the reliability diagram of the initial assessment when it was run."""
    from etgoa.experiments import figures

    made = [figures.deliveries(results["environments"], out / "deliveries.png")]
    cal = results.get("calibration")
    if cal:
        made.append(figures.reliability(cal["table"], cal["ece"],
                                        f"GOA, static, t = 0: {cal['episodes']} episodes, "
                                        f"{cal['rollouts']} rollouts", out / "reliability.png"))
    return figures.file_names(made)
