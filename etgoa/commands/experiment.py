"""`etgoa experiment performance|difficulty|calibration|frontier`: run an experiment, write results, figures, report.

    DIR/results.json   everything measured, including the statistics and verdicts
    DIR/episodes.csv   one row per episode
    DIR/*.png          the figures
    DIR/report.md      tables, statistics, hypothesis verdicts, calibration, compute
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from etgoa.experiments import calibration_experiment, difficulty, frontier, in_mission, performance, report
from etgoa.experiments.common import CSV_COLUMNS, load_specs
from etgoa.experiments.executors import LOCAL_CLUSTER
from etgoa.experiments.files import write_csv, write_json
from etgoa.experiments.runner import TRANSPORTS, episode_seeds
from etgoa.experiments.stats import ALPHA
from mission_specs.priors import PriorError
from mission_specs import BELIEFS, MAPPINGS, PREDICTIVES, SI_METHODS, TRIGGERS, SpecError


def _positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


CALIBRATION_PER_EPISODE = 10  # a short experiment gets a calibration of proportional cost
CALIBRATION_MAX = 1000  # enough for an ECE near 0.01 (docs/experiments.md)


def calibration_default(episodes: int) -> int:
    """The calibration episodes when --calibration-episodes is not given."""
    return min(CALIBRATION_PER_EPISODE * episodes, CALIBRATION_MAX)


def _non_negative(text: str) -> int:
    v = int(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _common_options(seed_default: int | None = 0) -> argparse.ArgumentParser:
    """The options every experiment takes, as a parent parser. One per subcommand: argparse shares a
    parent's actions with its children, so one child's set_defaults would change them all."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--episodes", type=_positive, default=None,
                        help="episodes per strategy and environment/arm (default: the specs' [experiment] episodes)")
    common.add_argument("--seed", type=int, default=seed_default, help="run seed S; episode i uses seed S * 1000003 + i")
    common.add_argument("--out", type=Path, default=None, help="output directory (default: out/<experiment>)")
    common.add_argument("--jobs", type=_positive, default=1,
                        help="parallel worker processes (of the local pool, or of --scheduler local)")
    common.add_argument("--scheduler", type=_scheduler, default=None, metavar="ADDRESS",
                        help="run the episodes on Dask distributed: tcp://HOST:PORT of a running scheduler, "
                             "or 'local' for a local cluster of --jobs workers (docs/scale.md)")
    common.add_argument("--rollouts", type=_positive, default=None, help="override the specs' rollouts per goal")
    common.add_argument("--si-method", choices=SI_METHODS, default=None,
                        help="override the specs' Surprise Index (gaussian: the authors' code)")
    common.add_argument("--mapping", choices=MAPPINGS, default=None,
                        help="override the specs' GOA mapping")
    common.add_argument("--belief", choices=BELIEFS, default=None,
                        help="override the specs' belief (certain: the paper's a-priori map corrected in view only)")
    common.add_argument("--predictive", choices=PREDICTIVES, default=None,
                        help="override the specs' trigger predictive (marginal: the paper's per-step SI)")
    common.add_argument("--trigger", choices=TRIGGERS, default=None,
                        help="override the specs' trigger (si: the paper's first step with SI <= delta; "
                             "evidence: accumulated evidence reaches 1 / delta)")
    common.add_argument("--paper", action="store_true",
                        help="the paper's agent: --belief certain --predictive marginal --trigger si")
    common.add_argument("--specs", nargs="+", default=None, metavar="SPEC", help="mission specs to run instead")
    common.add_argument("--transport", choices=sorted(TRANSPORTS), default="inprocess",
                        help="how episodes run: inprocess (direct calls) or mavlink (a lockstep SITL process per episode)")
    common.add_argument("--prior", default=None, metavar="FILE",
                        help="the belief's prior file for every spec (default: each spec's [belief] prior, "
                             "mission_specs/priors/shipped.toml unless it names another; `hand_set`: the priors "
                             "before any were fitted)")
    common.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return common


def configure(parser: argparse.ArgumentParser) -> None:
    common = _common_options()
    sub = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    perf = sub.add_parser("performance", parents=[common],
                          help="Experiment 1: deliveries of random / GOA / ET-GOA / periodic, static and dynamic")
    perf.add_argument("--calibration-episodes", type=_non_negative, default=None,
                      help="GOA static episodes for the calibration of the t = 0 success probability "
                           f"(default: {CALIBRATION_PER_EPISODE} x --episodes, at most {CALIBRATION_MAX}; 0: skip)")
    sub.add_parser("difficulty", parents=[common],
                   help="Experiment 2: confidence of easy->hard->easy vs hard->easy->hard")
    cal = sub.add_parser("calibration", parents=[common],
                         help="is the confidence asked mid-mission honest? forced assessments at steps --at, then commit")
    cal.add_argument("--at", type=_steps, default=list(in_mission.DEFAULT_AT),
                     help="steps at which the agent is asked, comma-separated (default: %(default)s)")
    cal.add_argument("--population", type=Path, default=None, metavar="FILE",
                     help="a mission population file or a shipped one by name (TOML: specs, weights, training and test seeds; "
                          "`shipped` = mission_specs/populations/shipped.toml): pooled, per-spec and subgroup figures")
    cal.add_argument("--split", choices=("test", "training"), default="test",
                     help="with --population: whose seeds to run (default: test; --seed is then not used)")
    front = sub.add_parser("frontier", parents=[_common_options(seed_default=None)],
                           help="deliveries against CPU per episode over ET-GOA's and the SI trigger's delta and "
                                "periodic's period (default: the dynamic world on the test seeds, run seed "
                                f"{frontier.DEFAULT_SEED})")
    front.add_argument("--evidence-deltas", default=_listed(frontier.EVIDENCE_DELTAS), metavar="D,D,...",
                       help="the evidence trigger's thresholds delta (fires at evidence 1 / delta; "
                            "default: %(default)s)")
    front.add_argument("--si-deltas", default=_listed(frontier.SI_DELTAS), metavar="D,D,...",
                       help="the paper's SI trigger's delta (default: %(default)s; '' for none)")
    front.add_argument("--periods", default=_listed(frontier.PERIODS), metavar="P,P,...",
                       help="periodic re-assessment every P steps (default: %(default)s; '' for none)")
    front.add_argument("--no-goa", action="store_true", help="leave out GOA, the one-assessment anchor")
    front.add_argument("--population", type=Path, default=None, metavar="FILE",
                       help="run every setting on a population's specs (or `shipped`), pooled by its weights, on "
                            "its test seeds (default run seed: the population's test seed)")


def _listed(values) -> str:
    return ",".join(f"{v:g}" for v in values)


def _scheduler(text: str) -> str:
    if text == LOCAL_CLUSTER or re.fullmatch(r"(tcp|tls)://[^\s/:]+:\d{1,5}", text):
        return text
    raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT or '{LOCAL_CLUSTER}', got {text!r}")


def _steps(text: str) -> list[int]:
    try:
        steps = sorted({int(k) for k in text.split(",") if k.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"steps must be whole numbers separated by commas, got {text!r}") from None
    if not steps or steps[0] < 0:
        raise argparse.ArgumentTypeError(f"steps must be >= 0, got {text!r}")
    return steps


def _specs(args: argparse.Namespace, default: list) -> list | None:
    """The run's specs with the command line's overrides, or None after printing why not."""
    if args.paper:
        args.belief, args.predictive = args.belief or "certain", args.predictive or "marginal"
        args.trigger = args.trigger or "si"
    try:
        return load_specs(args.specs or default, args.rollouts, args.si_method, args.mapping, args.belief,
                          args.predictive, args.trigger, args.prior)
    except PriorError as e:
        print(f"etgoa experiment: --prior: {e}", file=sys.stderr)
    except SpecError as e:
        for line in e.problems:
            print(line, file=sys.stderr)
    except OSError as e:
        print(f"etgoa experiment: {e}", file=sys.stderr)
    return None


def main(args: argparse.Namespace) -> int:
    if args.experiment == "calibration":
        return _calibration(args)
    if args.experiment == "frontier":
        from etgoa.commands.experiment_frontier import main as frontier_main
        return frontier_main(args, _specs)
    module = performance if args.experiment == "performance" else difficulty
    specs = _specs(args, module.DEFAULT_SPECS)
    if specs is None:
        return 2
    episodes = args.episodes or specs[0].experiment.episodes
    out = args.out or Path("out") / args.experiment
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    common = dict(episodes=episodes, seed=args.seed, jobs=args.jobs, transport=args.transport,
                  progress=not args.no_progress, scheduler=args.scheduler)
    # The example map needs no results: its episode, its drawing and matplotlib's imports (2-3 s of one
    # core) run beside the workers' episodes instead of after them, and so do the verdicts' imports
    with ThreadPoolExecutor(1, thread_name_prefix="beside-the-run") as beside:
        map_figure = beside.submit(module.map_figure, specs, episode_seeds(args.seed, episodes)[0], out)
        beside.submit(_import_statistics)  # the verdicts' scipy.stats (a second of imports), before they need it
        try:
            if module is performance:
                results, rows = performance.run(specs, performance.Settings(
                    calibration_episodes=calibration_default(episodes) if args.calibration_episodes is None
                    else args.calibration_episodes, **common))
                columns = CSV_COLUMNS
            else:
                results, rows = difficulty.run(specs, difficulty.Settings(**common))
                columns = difficulty.csv_columns(results)
        except ValueError as e:
            map_figure.cancel()
            print(f"etgoa experiment {args.experiment}: {e}", file=sys.stderr)
            return 2
        results["figures"] = module.result_figures(results, out) + map_figure.result()
    results["timing"]["total_s"] = round(time.perf_counter() - t0, 3)
    write_json(out / "results.json", results)
    write_csv(out / "episodes.csv", rows, columns)
    (out / "report.md").write_text((report.performance if module is performance else report.difficulty)(results))
    print(summary(results, out))
    return 0


def _import_statistics() -> None:
    from scipy import stats  # noqa: F401  (imported for the verdicts after the run)


def _p(p) -> str:
    return report.pv(p).replace(" ", "")


def summary(res: dict, out: Path) -> str:
    lines = []
    if res["experiment"] == "performance":
        lines.append(f"Experiment 1: {res['episodes']} episodes per strategy and environment, seed {res['seed']}")
        for env, by_s in res["environments"].items():
            lines.append(f"  {env:8s} " + "  ".join(f"{report.strategy_label(s)} {v['deliveries']}/{v['episodes']}"
                                                    f" ({v['assessments_mean']:.1f} assessments)"
                                                    for s, v in by_s.items()))
        for h, v in res["stats"]["hypotheses"].items():
            checks = ", ".join(f"{k} {_p(c['p'])}" for k, c in v["checks"].items())
            lines.append(f"  {h} {'holds' if v['holds'] else 'FAILS'}: {checks}")
        for env, c in res.get("against_periodic", {}).items():
            lines.append(f"  {env}: ET-GOA vs periodic {c['deliveries'][0]} vs {c['deliveries'][1]} deliveries "
                         f"(McNemar {_p(c['mcnemar']['p'])}), {report.fx(c['ratio'], 2)}x its assessments")
        cal = res.get("calibration")
        if cal:
            lines.append(f"  calibration (GOA, static, t=0): ECE {cal['ece']:.4f} over {cal['episodes']} episodes")
    else:
        lines.append(f"Experiment 2: {res['episodes']} episodes per arm, seed {res['seed']}")
        a, b = res["stats"]["arms"]
        for name, t in res["stats"]["points"].items():
            lines.append(f"  {name:13s} {a} {report.fx(t['mean_a'])} (n {t['n_a']})  {b} {report.fx(t['mean_b'])} "
                         f"(n {t['n_b']})  {_p(t['p'])}  {'ok' if t['holds'] else 'NOT ok'}")
        h3 = res["stats"]["hypotheses"]["H3"]
        lines.append(f"  H3 {'holds' if h3['holds'] else 'FAILS'} (alpha {ALPHA})")
    lines.append(f"  wall {res['timing']['total_s']:.1f} s; wrote {out}/results.json, episodes.csv, report.md, "
                 + ", ".join(res["figures"]))
    return "\n".join(lines)


def _calibration(args: argparse.Namespace) -> int:
    if args.transport != "inprocess":
        print("etgoa experiment calibration: runs in-process only (--transport inprocess)", file=sys.stderr)
        return 2
    if args.population is not None:
        return _population(args)
    specs = _specs(args, in_mission.DEFAULT_SPECS)
    if specs is None:
        return 2
    out = args.out or Path("out") / "calibration"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results, rows = calibration_experiment.run(specs, args.episodes or 1000, args.seed, args.at, args.jobs,
                                               not args.no_progress, args.scheduler)
    results["figures"] = calibration_experiment.write_figures(results, out)
    results["timing"]["total_s"] = round(time.perf_counter() - t0, 3)
    write_json(out / "results.json", results)
    write_csv(out / "calibration.csv", rows, calibration_experiment.CSV_COLUMNS)
    (out / "report.md").write_text(calibration_experiment.report(results))
    print("\n".join(calibration_experiment.summary_lines(results)))
    print(f"  wrote {out / 'results.json'}, calibration.csv, report.md, " + ", ".join(results["figures"]))
    return 0



def _population(args: argparse.Namespace) -> int:
    from etgoa.experiments import population_calibration
    from etgoa.experiments.population import PopulationError, read_population

    if args.specs:
        print("etgoa experiment calibration: --population names the specs; leave out --specs", file=sys.stderr)
        return 2
    try:
        pop = read_population(args.population)
    except PopulationError as e:
        print(f"etgoa experiment calibration: {e}", file=sys.stderr)
        return 2
    args.specs = [str(m.path) for m in pop.members]
    specs = _specs(args, [])
    if specs is None:
        return 2
    out = args.out or Path("out") / "calibration-population"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results, rows = population_calibration.run(pop, args.split, args.at, args.jobs, not args.no_progress,
                                               args.scheduler, args.episodes, specs)
    results["figures"] = population_calibration.write_figures(results, out)
    results["timing"]["total_s"] = round(time.perf_counter() - t0, 3)
    command = "etgoa experiment calibration " + " ".join(sys.argv[3:] if sys.argv[1:3] == ["experiment", "calibration"]
                                                         else sys.argv[1:])
    results["command"] = command
    write_json(out / "results.json", results)
    write_csv(out / "calibration.csv", rows, calibration_experiment.CSV_COLUMNS)
    (out / "report.md").write_text(population_calibration.report(results, command))
    print("\n".join(population_calibration.summary_lines(results)))
    print(f"  wrote {out / 'results.json'}, calibration.csv, report.md, " + ", ".join(results["figures"]))
    return 0
