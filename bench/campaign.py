"""The reliability campaign (`scripts/campaign`): the suite's attack tests at full strength, one table.

Each row runs a group of tests from the suite with `ETGOA_CAMPAIGN=1` (the tests scale
themselves up: 20k hostile datagrams instead of 3k, >= 500 generated specs per fuzzer, 1000 gcs
payloads) in its own pytest process, and reports pass/fail, the count of tests, the wall time
and any `campaign:` summary lines the tests print. Writes out/campaign.json; `--markdown`
prints the table as docs/reliability.md has it.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

GROUPS = [
    ("signing: forged frames at 2^48-1, replays across links and restarts, unsigned heartbeats",
     ["tests/sitl_sim/test_sitl_signing_attacks.py", "tests/companion/test_vehicle_link_signing.py"]),
    ("companion: forged REACHED/BROKEN/restart frames, 20k hostile datagrams, 30 % loss through a proxy",
     ["tests/e2e/test_e2e_hostile_link.py"]),
    ("gcs: hostile zenoh payloads (1000), bounded tables, strict JSON out",
     ["tests/etgoa/commands/test_gcs_hostile.py", "tests/companion/test_feed_decode_bounds.py"]),
    ("feed: secured router (TLS, users, per-vehicle ACL)", ["tests/companion/test_feed_secure.py"]),
    ("ground side: 2000 streams of forged/stepped-back times, a page behind, 1000 idle sockets, rebinding Host, "
     "20k ids, 62 kB assessments, a 3e7 grid, 20k 60 KiB floods into gcs and --record",
     ["tests/etgoa/test_feed_order.py", "tests/etgoa/dashboard/test_dashboard_limits.py",
      "tests/etgoa/commands/test_gcs_flood.py"]),
    ("specs: >= 500 generated and mutated specs, clean error or bounded run",
     ["tests/mission_specs/model/test_spec_fuzz.py", "tests/mission_specs/model/test_spec_limits.py"]),
    ("links and records: silent TCP clients, forged counts, corrupt and cut records",
     ["tests/etgoa_msgs/test_tcp_silent_client.py", "tests/companion/test_live_intake.py",
      "tests/etgoa/commands/test_record_corrupt.py"]),
    ("lossy links: identical lockstep episodes under loss, duplication, reordering",
     ["tests/e2e/test_e2e_transport_equivalence.py", "tests/e2e/test_e2e_link_health.py"]),
    ("service: one companion through 3 missions and 10 radio cuts of 5-60 s; --max-restarts and its backoff",
     ["tests/e2e/test_e2e_companion_soak.py"]),
]


def run_group(paths: list[str]) -> dict:
    env = dict(os.environ, ETGOA_CAMPAIGN="1", MAVLINK20="1")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", *paths],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    out = proc.stdout + proc.stderr
    passed = sum(int(n) for n in re.findall(r"(\d+) passed", out))
    failed = sum(int(n) for n in re.findall(r"(\d+) (?:failed|error)", out))
    notes = [line.split("campaign:", 1)[1].strip() for line in out.splitlines() if "campaign:" in line]
    return {"exit": proc.returncode, "passed": passed, "failed": failed, "wall_s": round(wall, 1), "notes": notes,
            "tail": out.strip().splitlines()[-3:]}


def markdown(rows: list[dict]) -> str:
    lines = ["| group | tests | result | wall | figures |", "|---|---|---|---|---|"]
    for r in rows:
        result = "pass" if r["exit"] == 0 else f"FAIL ({r['failed']} failed)"
        lines.append(f"| {r['group']} | {r['passed'] + r['failed']} | {result} | {r['wall_s']:.0f} s | "
                     f"{'; '.join(r['notes']) or '-'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/campaign", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "campaign.json"))
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    args = ap.parse_args(argv)
    rows = []
    for i, (name, paths) in enumerate(GROUPS, 1):
        print(f"[campaign {i}/{len(GROUPS)}] {name} ...", file=sys.stderr, flush=True)
        r = run_group(paths)
        r["group"], r["paths"] = name, paths
        rows.append(r)
        print(f"  {'pass' if r['exit'] == 0 else 'FAIL'}: {r['passed']} passed, {r['failed']} failed, "
              f"{r['wall_s']:.0f} s" + (f"; {'; '.join(r['notes'])}" if r["notes"] else ""), file=sys.stderr)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                          "groups": rows}, indent=1))
    print(markdown(rows))
    print(f"wrote {args.out}")
    return 0 if all(r["exit"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
