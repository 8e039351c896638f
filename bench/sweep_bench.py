"""The same sweep on the local process pool and on a local Dask cluster, back to back, ABBA.

`etgoa experiment performance --seed 42 --episodes N --calibration-episodes 0 --jobs 2` (8 N episodes)
runs four times as real processes, pool / Dask / Dask / pool (`--scheduler local --jobs 2`), so a
machine whose speed drifts within the run weighs on both sides alike. Each run's wall time is the
command's own (cluster start and stop included); the ratio is Dask's over the pool's, per pair and
pooled. The records must be the same, timings aside (episodes.csv without its compute and wall
columns), or the comparison is void and says so.

    python -m bench.sweep_bench [--episodes 200] [--pairs 2]
    scripts/bench --only sweep          # opt-in: minutes

Target (issue 21): Dask within 1.15x of the pool on the same sweep, records identical.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMING_COLUMNS = ("compute_ms", "wall_ms")
TARGET = 1.15


def _untimed_rows(out: Path) -> list[list[str]]:
    lines = (out / "episodes.csv").read_text().splitlines()
    keep = [i for i, c in enumerate(lines[0].split(",")) if c not in TIMING_COLUMNS]
    return [[row.split(",")[i] for i in keep] for row in lines]


def _sweep(out: Path, episodes: int, dask: bool) -> float:
    cmd = [sys.executable, "-m", "etgoa.cli", "experiment", "performance", "--seed", "42", "--episodes",
           str(episodes), "--calibration-episodes", "0", "--jobs", "2", "--no-progress", "--out", str(out)]
    if dask:
        cmd += ["--scheduler", "local"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "MAVLINK20": "1"})
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[3:])}: exit {proc.returncode}: {proc.stderr[-400:]}")
    return wall


def run(report: dict, episodes: int = 200, pairs: int = 2) -> None:
    entry: dict = {"episodes": 8 * episodes, "order": "pool, dask, dask, pool per two pairs",
                   "load_average_at_start": os.getloadavg()[0], "target": f"dask / pool <= {TARGET}"}
    walls = {"pool": [], "dask": []}
    with tempfile.TemporaryDirectory(prefix="etgoa-sweep-bench-") as tmp:
        reference = None
        for i in range(pairs):
            order = ("pool", "dask") if i % 2 == 0 else ("dask", "pool")
            for kind in order:
                out = Path(tmp) / f"{kind}{i}"
                print(f"[sweep] pair {i + 1}/{pairs}: {kind} ...", file=sys.stderr, flush=True)
                walls[kind].append(_sweep(out, episodes, kind == "dask"))
                rows = _untimed_rows(out)
                reference = rows if reference is None else reference
                if rows != reference:
                    entry["error"] = f"{kind} run {i + 1}: records differ from the first run's: the comparison is void"
    entry["pool_wall_s"] = [round(w, 2) for w in walls["pool"]]
    entry["dask_wall_s"] = [round(w, 2) for w in walls["dask"]]
    entry["ratio_per_pair"] = [round(d / p, 3) for p, d in zip(walls["pool"], walls["dask"])]
    entry["ratio"] = round(sum(walls["dask"]) / sum(walls["pool"]), 3)
    entry["records_identical"] = "error" not in entry
    entry["load_average_at_end"] = os.getloadavg()[0]
    entry["met"] = entry["records_identical"] and entry["ratio"] <= TARGET
    report["sweep"] = entry


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.sweep_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200, help="episodes per strategy and world (8 x N in all)")
    ap.add_argument("--pairs", type=int, default=2)
    args = ap.parse_args(argv)
    report: dict = {}
    run(report, args.episodes, args.pairs)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
