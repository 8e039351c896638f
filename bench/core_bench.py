"""`scripts/bench`: speed figures, each beside a baseline measured in the same run.

Sections (each can be skipped with --skip NAME):
  paths       the whole 3-goal assessment on the compiled path beside the numpy path (1000 and 25
              rollouts, probabilistic belief fresh and out of date, certain belief, and at 25 a belief
              changed since the last assessment, and one that has just taken a step's view; one thread
              and all, interleaved per assessment)
  assessment  3-goal GOA at 1000 rollouts x 250 steps; 25 rollouts vs a per-rollout,
              per-step Python loop over the same transition function (the baseline) and vs
              the authors' reported ~10 s
  si          one Surprise Index check per step
  experiment  all of Experiment 1 (2 environments x 4 strategies x 100 episodes) with --jobs 2
  sitl        SITL steps/s in lockstep with one and two links        (bench.sitl_bench)
  feed        zenoh publish-to-subscriber latency                      (bench.feed_bench)
  companion   companion per-step processing and trigger-to-mission latency (bench.agent_bench)
  fleet       5, 10 and 20 rovers in real time through one router: latency to the dashboard's
              stream, losses, CPU and memory (bench.fleet_bench; long, so only with --only fleet)
  sweep       a 1,600-episode sweep on the local pool and on a local Dask cluster, ABBA pairs
              (bench.sweep_bench; minutes, so only with --only sweep)
Writes JSON (default out/bench.json) and prints a table.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import itertools
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from companion import rollout_kernel
from companion.core import EtGoaCore
from companion.rollout_kernel import rollouts_for
from companion.rollouts import simulate
from companion.surprise import si_exact
from mission_specs.model.agent_view import AgentView
from mission_specs.model.kernel import transition
from mission_specs.model.observation import Observation
from mission_specs.model.policies import spec_policies
from mission_specs.model.chart import a_priori_map
from mission_specs.model.seeds import agent_rng
from mission_specs import Episode, load_spec
from sitl_sim.world import DeliveryWorld

FIRSTS = 5  # fresh cores whose first re-assessment is timed, per row of `paths`
AUTHORS_ASSESSMENT_S = 10.0  # one 3-goal GOA at 25 rollouts took 10-12 s in the authors' code (BRIEF §3)
ROOT = Path(__file__).resolve().parent.parent


def _timeit(fn, repeat: int, warmup: int = 1) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _bench_spec():
    spec = load_spec(ROOT / "mission_specs" / "experiment1_static.toml")
    # a 250-step budget so every assessment really rolls out the full horizon
    return dataclasses.replace(spec, episode=Episode(steps=250, delivery_budget=250))


def baseline_rollouts(model, cell: int, hits: int, goals, n: int, steps: int, budget: int, rng) -> np.ndarray:
    """The baseline: one rollout at a time, one step at a time, through the same kernel (N = 1)."""
    pol = model.policies
    t = model.tables
    delivered = []
    for g in goals:
        for _ in range(n):
            c, h, ok = cell, hits, False
            for k in range(1, steps + 1):
                u = rng.random(2)
                c = int(transition(np.array([c]), np.array([pol[g, c]]), u[:1], u[1:], t.in_dust, model.next_cell,
                                   model.action_noise, model.dust_slip)[0])
                h += int(t.in_crater[c])
                if h >= model.breaking_hits:
                    break
                if model.reach[g, c]:
                    ok = k <= budget
                    break
            delivered.append(ok)
    return np.array(delivered)


def _row_spec(belief: str, predictive: str, rollouts: int | None):
    spec = _bench_spec()
    a = dataclasses.replace(spec.assessment, predictive=predictive, rollouts=rollouts or spec.assessment.rollouts)
    return dataclasses.replace(spec, belief=dataclasses.replace(spec.belief, kind=belief), assessment=a)


def _assessed_core(belief: str = "certain", predictive: str = "marginal", compiled: bool | None = None,
                   rollouts: int | None = None):
    """A core that has made its initial assessment on the benchmark spec, and its observation; `compiled`
    picks the rollout path (None: as ETGOA_ROLLOUTS says)."""
    spec = _row_spec(belief, predictive, rollouts)
    policies = spec_policies(spec)
    world = DeliveryWorld(spec, policies)
    obs = world.reset(0)
    view = AgentView.of(spec)
    core = EtGoaCore(view, policies, agent_rng(0), "etgoa")
    if compiled is not None:
        core.model.compiled = compiled
        core.simulate = rollouts_for(compiled)
    core.reset(obs, a_priori_map(spec, 0))
    return spec, obs, core


def _make_stale(core, obs) -> None:
    """A view that has shown the map out of date: an a-priori cluster refuted where it should be, hazards
    no map had found elsewhere, so every sample relocates missing groups."""
    b = core.belief.map_belief
    hx, hy = b.prior_hazards[0, :2]
    b.update(hx, hy, [])
    b.update(obs.x, obs.y, np.array([[obs.x + 3.0, obs.y, 2.0, 0.0], [obs.x, obs.y + 3.0, 2.0, 1.0]]))
    assert b.out_of_date and b.refuted_ids


def _in_view(seen: np.ndarray, x: float, y: float, fov: float) -> np.ndarray:
    """The hazards the belief has seen that a view from (x, y) reports again (a step of a world that is as
    seen): reporting none would make them vanish, which changes the hazards every sample shares, not a step's
    usual new cells."""
    return seen[np.hypot(seen[:, 0] - x, seen[:, 1] - y) <= seen[:, 2] + fov]


def bench_paths(report: dict) -> None:
    """The whole 3-goal assessment (belief samples to confidences) on the compiled path beside the numpy
    path, both measured here, interleaved one assessment each in turn (the machine's speed drifts): numpy,
    compiled on one thread, compiled on all threads (forced, whatever the load-aware rule would pick)."""
    if not rollout_kernel.AVAILABLE:
        report["paths"] = {"skipped": "numba not installed (pip install 'etgoa[fast]')"}
        return
    from companion.warmup import warm, warm_kernels

    warm_kernels()
    all_threads = rollout_kernel.threads()
    out = {"threads": all_threads, "load_average_before": os.getloadavg()[0]}
    for name, belief, predictive, rollouts, stale, fresh in (
            ("probabilistic_1000", "probabilistic", "conditioned", 1000, False, False),
            ("probabilistic_out_of_date_1000", "probabilistic", "conditioned", 1000, True, False),
            ("certain_1000", "certain", "marginal", 1000, False, False),
            ("probabilistic_25", "probabilistic", "conditioned", 25, False, False),
            ("probabilistic_out_of_date_25", "probabilistic", "conditioned", 25, True, False),
            # the belief changed since the last assessment (in flight it has, nearly every step): what the
            # compiled path keeps per belief version is made again
            ("probabilistic_25_new_belief_version", "probabilistic", "conditioned", 25, False, True),
            # a step in flight: the belief has just viewed the cells one cell away (~20 new ones), each time
            # from a copy of the same assessed belief (the copy not timed), so what changed is what a step changes
            ("probabilistic_25_in_flight_step", "probabilistic", "conditioned", 25, False, "step"),
            # the same with the map known out of date: each new view also remakes where moved groups may land
            ("probabilistic_out_of_date_25_in_flight_step", "probabilistic", "conditioned", 25, True, "step"),
            ("probabilistic_out_of_date_1000_in_flight_step", "probabilistic", "conditioned", 1000, True, "step")):
        # what the companion runs before its first frame, on this row's settings: the first figures below are
        # of assessments after it, as a mission's are
        spec = _row_spec(belief, predictive, rollouts)
        warm(AgentView.of(spec), spec_policies(spec), a_priori_map(spec, 0))
        cores = {}
        for path in ("numpy", "compiled"):
            _, obs, core = _assessed_core(belief, predictive, path == "compiled", rollouts)
            if stale:
                _make_stale(core, obs)
            cores[path] = core
        out[f"{name}_compiled_first_ms"] = 1e3 * _timeit(lambda: cores["compiled"].assess_now(obs, "bench"), 1, 0)[0]
        # issue 19's "first in-flight assessment within 1.5x the median": one core's first re-assessment is a
        # single sample, so FIRSTS more fresh cores (each after its initial assessment, as a mission's) give it
        firsts = [out[f"{name}_compiled_first_ms"]]
        for _ in range(FIRSTS - 1):
            _, _, fresh_core = _assessed_core(belief, predictive, True, rollouts)
            if stale:
                _make_stale(fresh_core, obs)
            firsts.append(1e3 * _timeit(lambda: fresh_core.assess_now(obs, "bench"), 1, 0)[0])
        out[f"{name}_compiled_first_median_ms"] = statistics.median(firsts)
        # the process's very first against later cores' firsts, the same work: what is left of a compile or a
        # warm-up in flight, apart from the work a first assessment after a new view does anyway
        out[f"{name}_first_over_same_work"] = firsts[0] / statistics.median(firsts[1:])
        assessed = {id(c): copy.deepcopy(c.belief.map_belief) for c in cores.values()} if fresh == "step" else {}
        steps = iter(itertools.cycle([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]))

        def once(core):
            if fresh == "step":
                b = core.belief.map_belief = copy.deepcopy(assessed[id(core)])
                dx, dy = next(steps)
                assert b.update(obs.x + dx, obs.y + dy, _in_view(b.seen, obs.x + dx, obs.y + dy, b.fov_radius))
            elif fresh:
                core.belief.map_belief.version += 1
            t0 = time.perf_counter()
            core.assess_now(obs, "bench")
            return time.perf_counter() - t0
        times = {"numpy": [], "compiled_1_thread": [], "compiled_all_threads": []}
        reps = 200 if rollouts <= 25 else 20
        for rep in range(reps + 1):
            t_np = once(cores["numpy"])
            rollout_kernel.use_threads(1)
            t_1 = once(cores["compiled"])
            rollout_kernel.use_threads(all_threads)
            rollout_kernel.LOAD_AWARE = False
            t_all = once(cores["compiled"])
            rollout_kernel.LOAD_AWARE = True
            if rep:  # the first of each is a warm-up
                for k, v in zip(times, (t_np, t_1, t_all)):
                    times[k].append(v)
        for k, v in times.items():
            out[f"{name}_{k}_ms"] = 1e3 * statistics.median(v)
        out[f"{name}_speedup"] = out[f"{name}_numpy_ms"] / min(out[f"{name}_compiled_1_thread_ms"],
                                                               out[f"{name}_compiled_all_threads_ms"])
        out[f"{name}_first_over_median"] = out[f"{name}_compiled_first_median_ms"] / out[f"{name}_compiled_1_thread_ms"]
    out["load_average_after"] = os.getloadavg()[0]
    out["target"] = ("3 goals x 1000 x 250, probabilistic (also out of date): <= 5 ms; at 25 rollouts <= 0.3 ms; "
                     "the first in-flight assessment within 1.5x the median (first_over_median <= 1.5; "
                     "first_over_same_work: the process's first over later cores' firsts)")
    report["paths"] = out


def bench_assessment(report: dict) -> None:
    # the probabilistic belief (the default): M sampled maps and motion models per assessment
    _, pobs, pcore = _assessed_core("probabilistic", "conditioned")
    prob = _timeit(lambda: pcore.assess_now(pobs, "bench"), repeat=15)
    # the same once a view has shown the map out of date: an a-priori cluster refuted where it
    # should be, hazards no map had found elsewhere, so every sample relocates missing groups
    _, dobs, dcore = _assessed_core("probabilistic", "conditioned")
    _make_stale(dcore, dobs)
    stale = _timeit(lambda: dcore.assess_now(dobs, "bench"), repeat=15)
    spec, obs, core = _assessed_core("certain")
    full = _timeit(lambda: core.assess_now(obs, "bench"), repeat=15)
    model = core.model
    cell = model.grid.cell(obs.x, obs.y)
    goals = np.arange(len(spec.goals))
    rng = np.random.default_rng(0)
    vec25 = _timeit(lambda: simulate(model, cell, 0, goals, 25, 250, 250, rng), repeat=30)
    loop25 = _timeit(lambda: baseline_rollouts(model, cell, 0, goals, 25, 250, 250, rng), repeat=2, warmup=0)
    vec25_m, loop25_m = statistics.median(vec25), statistics.median(loop25)
    report["assessment"] = {
        "goals": len(goals), "horizon": 250,
        "rollouts_1000_ms_median": 1e3 * statistics.median(full), "rollouts_1000_ms_max": 1e3 * max(full),
        "probabilistic_belief_1000_ms_median": 1e3 * statistics.median(prob),
        "probabilistic_belief_1000_ms_max": 1e3 * max(prob),
        "probabilistic_vs_certain": statistics.median(prob) / statistics.median(full),
        "probabilistic_out_of_date_ms_median": 1e3 * statistics.median(stale),
        "probabilistic_out_of_date_ms_max": 1e3 * max(stale),
        "rollouts_25_vectorized_ms": 1e3 * vec25_m,
        "rollouts_25_python_loop_ms": 1e3 * loop25_m,
        "speedup_vs_python_loop": loop25_m / vec25_m,
        "speedup_vs_quoted_authors_10s": AUTHORS_ASSESSMENT_S / vec25_m,
        "target": "1000 rollouts well under 100 ms (probabilistic belief under 50 ms); 25 rollouts >= 1000x "
                  "faster than ~10 s",
    }


def bench_si(report: dict) -> None:
    _, obs, core = _assessed_core("certain")  # the paper's lookup tables; the conditioned predictive below
    p = core.predictions
    n = 20000
    observations = [Observation(step=1 + i % 200, x=obs.x, y=obs.y, craters=i % 7, dust=i % 5, hits=0,
                                in_dust=False, crater_hit=False) for i in range(n)]
    t0 = time.perf_counter()
    for o in observations:
        core.surprise(o)
    per_obs = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for i in range(n):
        p.surprise(1 + i % 200, "craters", i % 7)
    per_lookup = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for i in range(n // 10):  # baseline: the definition evaluated from the pmf at every step
        c = p.counts["craters"][i % 200]
        si_exact(c / max(c.sum(), 1), i % 7)
    per_naive = (time.perf_counter() - t0) / (n // 10)
    # the conditioned predictive (the default): SI from weighted particles, then the reweighting
    _, cobs, ccore = _assessed_core("probabilistic", "conditioned")
    cp = ccore.predictions
    m = 2000
    t0 = time.perf_counter()
    for i in range(m):
        k = 1 + i % 200
        {mm: cp.surprise(k, mm, v) for mm, v in (("craters", i % 7), ("dust", i % 5))}
        cp.absorb(k, {"craters": i % 7, "dust": i % 5})
    per_conditioned = (time.perf_counter() - t0) / m
    report["si"] = {"per_step_us": per_obs * 1e6, "per_marginal_lookup_us": per_lookup * 1e6,
                    "naive_from_pmf_us": per_naive * 1e6, "speedup_vs_naive": per_naive / per_lookup,
                    "conditioned_per_step_us": per_conditioned * 1e6,
                    "target": "marginal tables under 5 us per step (both marginals); conditioned under 2 ms"}


def bench_experiment(report: dict, jobs: int = 2, episodes: int = 100, seed: int = 101) -> None:
    """All of Experiment 1 on each rollout path, the numpy one as the baseline of the same run; then each
    strategy's deliveries and assessments on the two paths, episode by episode (the paths draw differently, so
    issue 19 asks for no significant difference, paired: McNemar on deliveries, a paired t on assessments)."""
    entry = {"target": "under 120 s with --jobs 2; compiled >= 3x faster than numpy, deliveries and assessments "
                       "per strategy not significantly different (paired)",
             "quoted_authors_equivalent_min": 97.0 * (2 * 4) / 6}  # 29 min per 180 episodes, scaled to 800
    results = {}
    for path in ("numpy", "auto"):
        out = ROOT / "out" / f"bench-experiment-{path}"
        cmd = [sys.executable, "-m", "etgoa.cli", "experiment", "performance", "--episodes", str(episodes),
               "--jobs", str(jobs), "--seed", str(seed), "--out", str(out), "--calibration-episodes", "0"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "ETGOA_ROLLOUTS": path})
        name = "numpy" if path == "numpy" else "compiled"
        entry[f"{name}_wall_s"] = time.perf_counter() - t0
        entry["command"] = " ".join(cmd[1:])
        if proc.returncode == 0 and (out / "results.json").exists():
            results[name] = json.loads((out / "results.json").read_text())
            entry[f"{name}_deliveries"] = {env: {s: v.get("deliveries") for s, v in strat.items()}
                                           for env, strat in results[name].get("environments", {}).items()}
        else:
            entry[f"{name}_stderr_tail"] = proc.stderr[-500:]
    if "compiled_wall_s" in entry:
        entry["speedup"] = entry["numpy_wall_s"] / entry["compiled_wall_s"]
    if len(results) == 2:
        entry["paired"] = _paths_paired(results["numpy"], results["compiled"], ROOT / "out")
    report["experiment1"] = entry


def _paths_paired(numpy_res: dict, compiled_res: dict, out: Path) -> dict:
    """Per environment and strategy: deliveries (McNemar p) and mean assessments (paired t p), numpy / compiled."""
    import csv

    from scipy import stats

    from etgoa.experiments.stats import mcnemar

    def assessments(path: str) -> dict:
        rows = csv.DictReader((out / f"bench-experiment-{path}" / "episodes.csv").open())
        per: dict = {}
        for r in rows:
            per.setdefault((r["group"], r["strategy"]), []).append(int(r["assessments"]))
        return per

    a_np, a_c = assessments("numpy"), assessments("auto")
    paired = {}
    for env, by_s in numpy_res["environments"].items():
        for strat, v in by_s.items():
            d_np, d_c = v["delivered"], compiled_res["environments"][env][strat]["delivered"]
            n_np, n_c = np.array(a_np[(env, strat)], float), np.array(a_c[(env, strat)], float)
            same = bool(np.array_equal(n_np, n_c))
            t_p = 1.0 if same else float(stats.ttest_rel(n_np, n_c).pvalue)
            paired[f"{env}/{strat}"] = {"deliveries": [int(sum(d_np)), int(sum(d_c))],
                                        "mcnemar_p": mcnemar(d_np, d_c)["p"],
                                        "assessments_mean": [float(n_np.mean()), float(n_c.mean())],
                                        "assessments_paired_t_p": t_p}
    low = min(min(c["mcnemar_p"], c["assessments_paired_t_p"]) for c in paired.values())
    paired["smallest_p"] = low
    paired["verdict"] = ("not significantly different at 0.05 (smallest p %.3g of %d tests)" % (low, 2 * (len(paired) - 1))
                         if low >= 0.05 else "DIFFERENT at 0.05 in at least one (smallest p %.3g)" % low)
    return paired


def _plugin(report: dict, module: str, name: str) -> None:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as e:
        report[name] = {"skipped": f"{module} not available ({e})"}
        return
    mod.run(report)


SECTIONS = {
    "assessment": bench_assessment,
    "paths": bench_paths,
    "si": bench_si,
    "experiment": bench_experiment,
    "sitl": lambda r: _plugin(r, "bench.sitl_bench", "sitl"),
    "feed": lambda r: _plugin(r, "bench.feed_bench", "feed"),
    "companion": lambda r: _plugin(r, "bench.agent_bench", "companion"),
    "dashboard": lambda r: r.update(dashboard=importlib.import_module("bench.dashboard_bench").run()),
    "sensing": lambda r: _plugin(r, "bench.sensing_bench", "sensing"),
    "fleet": lambda r: _plugin(r, "bench.fleet_bench", "fleet"),
    "sweep": lambda r: _plugin(r, "bench.sweep_bench", "sweep"),
}
OPT_IN = {"fleet", "sweep"}  # minutes each: run when named with --only


def _print(report: dict) -> None:
    for section, vals in report.items():
        if not isinstance(vals, dict):
            continue
        print(f"[{section}]")
        for k, v in vals.items():
            if isinstance(v, float):
                v = f"{v:,.3f}"
            if "quoted" in k:  # a figure from elsewhere (the authors' code, BRIEF §3), never measured here
                v = f"{v}  [quoted: the authors' reported time, not measured in this run]"
            print(f"  {k:34s} {v}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/bench", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "bench.json"))
    ap.add_argument("--skip", action="append", default=[], choices=list(SECTIONS))
    ap.add_argument("--only", action="append", default=[], choices=list(SECTIONS))
    ap.add_argument("--experiment-seed", type=int, default=101, help="run seed of the experiment section (101)")
    args = ap.parse_args(argv)
    sections = {**SECTIONS, "experiment": lambda r: bench_experiment(r, seed=args.experiment_seed)}
    report = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform(),
                          "numpy": np.__version__}, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    for name, fn in sections.items():
        if name in args.skip or (args.only and name not in args.only) or (name in OPT_IN and name not in args.only):
            continue
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        try:
            fn(report)
        except Exception as e:  # one broken section must not hide the others' figures
            report[name] = {"error": f"{type(e).__name__}: {e}"}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2))
    _print(report)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
