"""`etgoa experiment frontier`: the compute frontier's run, files and summary (etgoa/experiments/frontier.py).

    DIR/results.json   every point's means, intervals and paired differences against the shipped ET-GOA
    DIR/episodes.csv   one row per (setting, spec, episode) with its CPU
    DIR/frontier.png   deliveries against CPU s / episode (and .svg)
    DIR/report.md      the summary, the frontier's table, the compute breakdown
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Callable

from etgoa.experiments import frontier, frontier_report
from etgoa.experiments.common import SHIPPED
from etgoa.experiments.files import write_csv, write_json
from etgoa.experiments.frontier_figure import frontier as frontier_png

DEFAULT_SPECS = [SHIPPED["experiment1_dynamic"]]
DEFAULT_EPISODES = 100
PREFIX = "etgoa experiment frontier"


class ArgumentProblem(ValueError):
    """A bad argument: one line, naming the option."""


def _values(option: str, text: str, kind, low, high=None) -> list:
    try:
        values = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ArgumentProblem(f"{option}: expected {kind.__name__}s separated by commas, got {text!r}") from None
    bad = [v for v in values if v < low or (high is not None and v >= high)]
    if bad:
        span = f"in ({low:g}, {high:g})" if high is not None else f">= {low}"
        raise ArgumentProblem(f"{option}: every value must be {span}, got {bad[0]:g}")
    if len(set(values)) != len(values):
        raise ArgumentProblem(f"{option}: a value appears twice in {text!r}")
    return values


def sweep(args: argparse.Namespace) -> list[frontier.Point]:
    """The points the command line asks for; ArgumentProblem on a bad list."""
    evidence = _values("--evidence-deltas", args.evidence_deltas, float, 1e-12, 1.0)
    si = _values("--si-deltas", args.si_deltas, float, 1e-12, 1.0)
    periods = _values("--periods", args.periods, int, 1)
    if frontier.SHIPPED_DELTA not in evidence:
        raise ArgumentProblem(f"--evidence-deltas must hold the shipped {frontier.SHIPPED_DELTA:g}, the reference "
                              "of the paired differences")
    return frontier.points(evidence, si, periods, not args.no_goa)


def main(args: argparse.Namespace, load: Callable) -> int:
    """`load(args, default_paths)`: the specs with the command line's overrides, or None (problems printed)."""
    try:
        if args.trigger or args.paper:
            raise ArgumentProblem("the sweep sets the trigger itself: leave out --trigger and --paper "
                                  "(--belief and --predictive apply)")
        if args.transport != "inprocess":
            raise ArgumentProblem("--transport: CPU is measured in-process only (--transport inprocess)")
        if args.population is not None and args.specs:
            raise ArgumentProblem("--population names the specs: leave out --specs")
        pts = sweep(args)
    except ArgumentProblem as e:
        print(f"{PREFIX}: {e}", file=sys.stderr)
        return 2
    weights, seed = None, frontier.DEFAULT_SEED
    if args.population is not None:
        from etgoa.experiments.population import PopulationError, read_population
        try:
            pop = read_population(args.population)
        except PopulationError as e:
            print(f"{PREFIX}: {e}", file=sys.stderr)
            return 2
        args.specs = [str(m.path) for m in pop.members]
        weights, seed = [m.weight for m in pop.members], pop.test.seed
    specs = load(args, DEFAULT_SPECS)
    if specs is None:
        return 2
    seed = seed if args.seed is None else args.seed
    out = args.out or Path("out") / "frontier"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        results, rows = frontier.run(specs, frontier.Settings(
            episodes=args.episodes or DEFAULT_EPISODES, seed=seed, jobs=args.jobs, transport=args.transport,
            progress=not args.no_progress, scheduler=args.scheduler, points=pts, weights=weights))
    except ValueError as e:
        print(f"{PREFIX}: {e}", file=sys.stderr)
        return 2
    png = frontier_png(results, out / "frontier.png")
    results["figures"] = [png.name, png.with_suffix(".svg").name]
    results["timing"]["total_s"] = round(time.perf_counter() - t0, 3)
    argv = sys.argv[1:]
    results["command"] = "etgoa " + " ".join(argv) if argv[:2] == ["experiment", "frontier"] else PREFIX
    write_json(out / "results.json", results)
    write_csv(out / "episodes.csv", rows, frontier.CSV_COLUMNS)
    (out / "report.md").write_text(frontier_report.report(results, results["command"]))
    print("\n".join(frontier_report.summary_lines(results)))
    print(f"  wall {results['timing']['total_s']:.1f} s; wrote {out}/results.json, episodes.csv, report.md, "
          + ", ".join(results["figures"]))
    return 0
