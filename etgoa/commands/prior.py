"""`etgoa prior fit --population FILE --out PRIORS.toml`: the belief's priors fitted on a population's
training missions (etgoa/experiments/prior_fit.py), written with their provenance (mission_specs/priors.py).

`etgoa prior recalibrate --records DIR/results.json --prior PRIORS.toml --out PRIORS.toml`: the reported
probability's recalibration fitted on a training calibration run's records (etgoa/experiments/recalibration_fit.py),
written into the prior file as its [prior.recalibration]; `--cross-fit DIR` writes instead the out-of-sample
report of the training split's two halves."""
from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    fit = sub.add_parser("fit", help="fit the priors by empirical Bayes on the population's training split")
    fit.add_argument("--population", required=True, metavar="FILE",
                     help="a mission population file, or a shipped one by name (`shipped`)")
    fit.add_argument("--out", type=Path, required=True, help="the prior file to write (TOML)")
    fit.add_argument("--episodes", type=_positive, default=None,
                     help="training episodes per spec (default: the split's count)")
    fit.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    fit.add_argument("--candidate", action="append", default=[], choices=["chart-states", "motion-mixture"],
                     help="also write the values of a candidate not adopted (prior_fit.NOT_ADOPTED; repeatable): "
                          "`chart-states` the change_* fields, `motion-mixture` [[prior.motion_components]]; "
                          "docs/experiments.md says why each is off")
    rc = sub.add_parser("recalibrate", help="fit the reported probability's recalibration on a training calibration "
                                            "run's records and write it into a prior file")
    rc.add_argument("--records", type=Path, required=True,
                    help="results.json of `etgoa experiment calibration --population P --split training`")
    rc.add_argument("--prior", default="shipped", help="the prior file the run used, to add the table to "
                                                       "(default: shipped)")
    rc.add_argument("--out", type=Path, default=None, help="the prior file to write (TOML)")
    rc.add_argument("--cross-fit", type=Path, default=None, metavar="DIR",
                    help="write no prior: fit on each half of the episodes, report the other half (DIR/report.md)")


def main(args: argparse.Namespace) -> int:
    if args.action == "recalibrate":
        from etgoa.commands.recalibrate import main as recalibrate
        return recalibrate(args)
    from etgoa.experiments import prior_fit
    from etgoa.experiments.population import PopulationError, read_population
    from mission_specs import SpecError

    try:
        pop = read_population(args.population)
    except PopulationError as e:
        print(f"etgoa prior fit: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        values, stale, n = prior_fit.fit(pop, args.episodes, not args.no_progress)
    except SpecError as e:
        print(f"etgoa prior fit: {e.problems[0]}", file=sys.stderr)
        return 2
    off = {f for name, names in prior_fit.NOT_ADOPTED.items() if name not in args.candidate for f in names}
    values = {k: v for k, v in values.items() if k not in off}
    argv = sys.argv[1:]
    command = "etgoa " + " ".join(shlex.quote(a) for a in argv) if argv[:2] == ["prior", "fit"] else \
        f"etgoa prior fit --population {args.population} --out {args.out}" + \
        (f" --episodes {args.episodes}" if args.episodes else "") + "".join(f" --candidate {c}" for c in args.candidate)
    prior_fit.write(args.out, pop, values, stale, n, command)
    shown = ", ".join(f"{k} {len(v)}" if isinstance(v, (list, tuple)) else f"{k} {v:.3g}" for k, v in values.items())
    print(f"fitted on {pop.path} training seed {pop.training.seed}, {n} episodes per spec "
          f"({time.perf_counter() - t0:.1f}s): {shown}")
    print(f"  stale maps: {stale}")
    print(f"  wrote {args.out}")
    return 0
