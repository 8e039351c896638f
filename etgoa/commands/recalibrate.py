"""`etgoa prior recalibrate`: the reported probability's recalibration from a training calibration run's records."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import shlex
import sys
from pathlib import Path


def _load(path: Path) -> dict:
    try:
        res = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: cannot read: {e}") from None
    for k in ("population", "split", "seed", "episodes", "weights", "records"):
        if k not in res:
            raise ValueError(f"{path}: {k}: missing (not a `--population` calibration run's results.json)")
    if res["split"] != "training":
        raise ValueError(f"{path}: split: a recalibration is fitted on the training split, got {res['split']!r}")
    return res


def _weights(res: dict):
    import numpy as np
    return np.array([res["weights"][r["spec"]] / res["episodes"] for r in res["records"]])


def main(args: argparse.Namespace) -> int:
    from etgoa.experiments import prior_fit, recalibration_fit as rf
    from mission_specs.priors import PriorError, read_prior

    try:
        res = _load(args.records)
    except ValueError as e:
        print(f"etgoa prior recalibrate: {e}", file=sys.stderr)
        return 2
    recs, w = res["records"], _weights(res)
    if args.cross_fit is not None:
        from etgoa.experiments.recalibration_report import cross_fit_report
        text = cross_fit_report(res, w, args.records)
        args.cross_fit.mkdir(parents=True, exist_ok=True)
        (args.cross_fit / "report.md").write_text(text)
        print(text)
        return 0
    if args.out is None:
        print("etgoa prior recalibrate: --out: required unless --cross-fit", file=sys.stderr)
        return 2
    try:
        prior = read_prior(args.prior)
    except PriorError as e:
        print(f"etgoa prior recalibrate: {e}", file=sys.stderr)
        return 2
    argv = sys.argv[1:]
    command = ("etgoa " + " ".join(shlex.quote(a) for a in argv) if argv[:2] == ["prior", "recalibrate"] else
               f"etgoa prior recalibrate --records {args.records} --prior {args.prior} --out {args.out}")
    prov = {"population": res["population"], "split": res["split"], "seed": res["seed"],
            "episodes": res["episodes"], "records": len(recs), "at": list(res.get("at", [])),
            "records_command": res.get("command", ""), "rollout_path": res.get("rollout_path", ""),
            "sigma_shift": rf.SIGMA_SHIFT, "sigma_log_slope": rf.SIGMA_LOG_SLOPE,
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "command": command}
    commit = prior_fit._commit()
    if commit:
        prov["commit"] = commit
    recal = rf.fit(recs, w, provenance=prov)
    text = rf.with_table(Path(prior.path).read_text(), recal)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    read_prior(args.out)  # what was written reads back
    print(f"fitted {len(recal.cells)} cells on {len(recs)} records of {res['population']} training seed "
          f"{res['seed']}; wrote {args.out}")
    return 0
