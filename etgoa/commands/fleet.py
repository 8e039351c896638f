"""`etgoa fleet SPEC --rovers N`: N rovers (SITL + companion pairs) behind one zenoh router, watched
by the dashboard and the text ground station, on loopback.

Rover k is MAVLink system k and vehicle `rover<k>` with ports and a seed of its own
(etgoa/fleet_rovers.py); every companion is a zenoh client of the router this process hosts,
and so are `etgoa dashboard` (the page: a line per rover, the selected one's map and timeline)
and `etgoa gcs` (the table on this terminal, or its lines in OUT/gcs.log with --no-view).
Each rover runs `--episodes` episodes back to back (0: until stopped); every finished one is a
line of OUT/fleet.jsonl with its seed and the companion's outcome, and OUT/fleet.json says how
the fleet was run. SIGTERM, SIGHUP or Ctrl-C stop every child (checked by pid in the tests) and
mark the record partial, as `etgoa run` does.
"""
from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import mission_specs
from mission_specs import STRATEGIES, load_spec_or_report
from etgoa.commands.run import STOP_SIGNALS, Stopped, _raise_stopped
from etgoa.fleet_rovers import MAX_ROVERS, Rover, Settings
from etgoa.processes import stop

DEFAULT_OUT = "out/fleet"
DEFAULT_HTTP = "127.0.0.1:8080"
RECORD = "fleet.jsonl"
POLL_S = 0.2


def configure(p):
    p.add_argument("spec", help="mission-spec file (TOML), or the name of a shipped spec (demo, ...)")
    p.add_argument("--rovers", type=int, default=3, metavar="N", help=f"rovers in the fleet (1..{MAX_ROVERS}; default 3)")
    p.add_argument("--seed", type=int, default=0,
                   help="rover k's episode j runs seed SEED + (k-1) + j*N (default 0)")
    p.add_argument("--episodes", type=int, default=1, metavar="K", help="episodes per rover, back to back (0: until stopped)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="SITL steps per second (default 1: a real rover's pace)")
    p.add_argument("--realtime", action="store_true",
                   help="free-running clocks instead of lockstep (outcomes may then differ from solo runs)")
    p.add_argument("--strategy", choices=STRATEGIES)
    p.add_argument("--gcs", metavar="URL",
                   help="every SITL's GCS stream to this one address, e.g. udpout:127.0.0.1:14550 for QGC "
                        "(vehicles told apart by system id)")
    p.add_argument("--http", default=DEFAULT_HTTP, metavar="HOST:PORT",
                   help=f"the dashboard's address (default {DEFAULT_HTTP}; port 0 picks a free one)")
    p.add_argument("--no-dashboard", action="store_true", help="no dashboard process")
    p.add_argument("--no-view", action="store_true", help="the gcs writes OUT/gcs.log instead of this terminal")
    p.add_argument("--out", default=DEFAULT_OUT, help="folder for the record (default out/fleet, then out/fleet-2, ...)")
    p.add_argument("--timeout", type=float, default=600.0, help="give an episode up after this many seconds")


def main(args) -> int:
    if not 1 <= args.rovers <= MAX_ROVERS:
        print(f"etgoa fleet: --rovers must be 1..{MAX_ROVERS}, got {args.rovers}", file=sys.stderr)
        return 2
    if args.episodes < 0 or not args.speedup > 0:
        print("etgoa fleet: --episodes must be >= 0 and --speedup > 0", file=sys.stderr)
        return 2
    args.spec = str(mission_specs.resolve(args.spec))
    spec = load_spec_or_report(args.spec)
    if spec is None:
        return 2
    from mission_specs.model.policies import spec_policies

    spec_policies(spec)  # trained (or loaded) once, before 2N processes want them
    out = _fresh_out(args.out)
    if out is None:
        print(f"etgoa fleet: {args.out} already holds a fleet record: give a new --out, or remove it", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    from etgoa_msgs.zenoh_config import embedded_router

    router = embedded_router()
    # every SITL's GCS stream lands here unless --gcs says where: a socket held open, not a port
    # that is merely free now (fleet_rovers.py, "Ports"); nothing reads it, the kernel drops the excess
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    gcs_url = args.gcs or f"udpout:127.0.0.1:{sink.getsockname()[1]}"
    settings = Settings(args.spec, out, router.endpoint, args.rovers, args.seed, args.speedup, not args.realtime,
                        args.strategy, gcs_url, args.episodes)
    rovers = [Rover(k, settings) for k in range(1, args.rovers + 1)]
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    py = [sys.executable, "-m", "etgoa.cli"]
    delta = ",".join(f"{m}={d:g}" for m, d in spec.assessment.delta.items())
    meta = {"spec": args.spec, "rovers": args.rovers, "seed": args.seed, "episodes": args.episodes,
            "speedup": args.speedup, "lockstep": not args.realtime, "strategy": args.strategy,
            "zenoh": router.endpoint, "pid": os.getpid()}
    print(f"[etgoa fleet] {spec.name}: {args.rovers} rovers (rover1..rover{args.rovers}, system ids 1..{args.rovers}), "
          f"seeds from {args.seed}, {args.speedup:g} steps/s, {'realtime' if args.realtime else 'lockstep'}; "
          f"zenoh router {router.endpoint}; record {out}", flush=True)
    watchers: dict[str, subprocess.Popen] = {}
    logs = []
    previous = {s: signal.signal(s, _raise_stopped) for s in STOP_SIGNALS}
    stopped_by, t0 = None, time.monotonic()
    try:
        if not args.no_dashboard:
            logs.append(open(out / "dashboard.log", "w"))
            watchers["dashboard"] = subprocess.Popen(py + ["dashboard", "--zenoh-connect", router.endpoint,
                                                           "--http", args.http], env=env,
                                                     stdout=logs[-1], stderr=subprocess.STDOUT)
        gcs_out = None if not args.no_view else logs.append(open(out / "gcs.log", "w")) or logs[-1]
        watchers["gcs"] = subprocess.Popen(py + ["gcs", "--zenoh-connect", router.endpoint, "--record",
                                                 str(out / "feed.jsonl"), "--si-threshold", delta],
                                           env=env, stdout=gcs_out, stderr=subprocess.STDOUT if gcs_out else None)
        if "dashboard" in watchers:
            url = _dashboard_url(out / "dashboard.log", watchers["dashboard"])
            meta["dashboard"] = url
            print(f"[etgoa fleet] dashboard {url or '(did not start: see ' + str(out / 'dashboard.log') + ')'}",
                  flush=True)
        (out / "fleet.json").write_text(json.dumps(meta) + "\n")
        for rover in rovers:
            rover.start(env)
        _supervise(rovers, env, out / RECORD, args.timeout)
        time.sleep(1.0)  # the watchers show the last messages
    except (Stopped, KeyboardInterrupt) as e:
        stopped_by = e.args[0] if isinstance(e, Stopped) else "SIGINT"
    finally:
        for s in (*STOP_SIGNALS, signal.SIGINT):  # a second signal must not cut the cleanup short
            signal.signal(s, signal.SIG_IGN)
        for rover in rovers:
            rover.stop()
        for name in ("gcs", "dashboard"):
            stop(watchers.get(name), grace_s=3.0)
        for f in logs:
            f.close()
        router.close()
        sink.close()
        for s, h in previous.items():
            signal.signal(s, h)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    finished = [r for rover in rovers for r in rover.done]
    for name in ("gcs", "dashboard"):  # what each watcher missed, when its output is in a file
        said = _missed_line(out / f"{name}.log")
        if said:
            print(f"[etgoa fleet] {said}", flush=True)
    if stopped_by is not None:
        meta.update(partial=True, stopped_by=stopped_by, after_s=round(time.monotonic() - t0, 1))
        (out / "fleet.json").write_text(json.dumps(meta) + "\n")
        print(f"[etgoa fleet] stopped by {stopped_by} after {time.monotonic() - t0:.1f} s; every child stopped; "
              f"{len(finished)} episodes finished; record {out} is partial", file=sys.stderr)
        return 128 + int(getattr(signal, stopped_by, signal.SIGINT))
    failed = [r for r in finished if r["result"] is None]
    tally: dict[str, int] = {}
    for r in finished:
        key = r["result"]["outcome"] if r["result"] else "no outcome"
        tally[key] = tally.get(key, 0) + 1
    print(f"[etgoa fleet] {len(finished)} episodes in {time.monotonic() - t0:.1f} s: "
          f"{', '.join(f'{n} {k}' for k, n in sorted(tally.items()))}; record {out / RECORD}", flush=True)
    return 1 if failed else 0


def _supervise(rovers: list[Rover], env: dict, record: Path, timeout: float) -> None:
    """Until every rover ran its episodes: note each that ends, start its next."""
    with open(record, "a", buffering=1) as f:
        while any(r.procs for r in rovers):
            for rover in rovers:
                if not rover.procs:
                    continue
                late = time.monotonic() - rover.started > timeout
                if rover.poll() and not late:
                    continue
                done = rover.finish(timed_out=late)
                f.write(json.dumps(done) + "\n")
                print(f"[etgoa fleet] {done['vehicle']} episode {done['episode']} (seed {done['seed']}): "
                      f"{done['line'] or 'no outcome' + (' (timed out)' if late else '')}", flush=True)
                if rover.more():
                    rover.start(env)
            time.sleep(POLL_S)


def _missed_line(log: Path) -> str | None:
    try:
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if "feed messages missed" in ln]
    except OSError:
        return None
    return lines[-1] if lines else None


def _fresh_out(text: str) -> Path | None:
    out = Path(text)
    if text == DEFAULT_OUT:
        n = 1
        while (out / RECORD).exists() or (out / "fleet.json").exists():
            n += 1
            out = Path(f"{DEFAULT_OUT}-{n}")
    return None if (out / RECORD).exists() or (out / "fleet.json").exists() else out


def _dashboard_url(log: Path, proc: subprocess.Popen, wait_s: float = 30.0) -> str | None:
    """The URL the dashboard printed at start (None if it exited or never said)."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        m = re.search(r"etgoa dashboard: (http://\S+/)", log.read_text(errors="replace"))
        if m:
            return m.group(1)
        if proc.poll() is not None:
            return None
        time.sleep(0.1)
    return None
