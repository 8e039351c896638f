"""`etgoa run SPEC`: the main job — SITL rover, ET-GOA companion and a ground-station view, on loopback.

Three real processes, wired as they would be on a vehicle: the SITL's onboard stream goes to
the companion over UDP, the companion publishes its feed as a zenoh client of a router this
command hosts on loopback, and an `etgoa gcs` process, another client, shows the live view. The SITL also sends its GCS stream to
`--gcs` (default: a free local port), so MAVProxy or QGroundControl can watch too.

The router is this process's so that the record is complete: its recorder subscribes before the
companion starts and writes the feed and every MAVLink frame into OUT/run.mcap as they come
(etgoa/records/, docs/records.md).
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import mission_specs
from mission_specs import STRATEGIES, load_spec_or_report
from etgoa_msgs.ports import free_port
from etgoa.processes import stop

MCAP, TLOG_LINKS, LAYOUT = "run.mcap", "sitl.tlog.links", "foxglove-layout.json"


DEFAULT_OUT = "out/run"
# SIGINT arrives as KeyboardInterrupt; these two killed the parent alone and orphaned its children
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Stopped(Exception):
    """A stop signal reached `etgoa run`: the children are stopped and the record marked partial."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_stopped(signum, _frame):
    raise Stopped(signum)

RECORD_FILES = ("run.json", "sitl.tlog", "assessments.jsonl", "run.mcap", "feed.jsonl")


def configure(p):
    p.add_argument("spec", help="mission-spec file (TOML), or the name of a shipped spec (demo, experiment1_static, ...)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (the world instance and the rollouts)")
    p.add_argument("--speedup", type=float, default=10.0, help="SITL speedup (steps per second at 1x: 1)")
    p.add_argument("--realtime", action="store_true",
                   help="free-running clock instead of lockstep (decisions may then differ from in-process runs)")
    p.add_argument("--strategy", choices=STRATEGIES)
    p.add_argument("--gcs", help="also send the SITL's GCS stream here, e.g. udpout:127.0.0.1:14550 for QGC")
    p.add_argument("--vehicle-id", default="rover1")
    p.add_argument("--out", default=DEFAULT_OUT,
                   help="folder for the record: run.mcap, assessments.jsonl, feed.jsonl, sitl.tlog (etgoa replay / plot read it)")
    p.add_argument("--no-view", action="store_true", help="no gcs view process")
    p.add_argument("--timeout", type=float, default=120.0, help="give up after this many seconds")
    p.add_argument("--sensing", choices=("etgoa", "obstacle"), default="etgoa",
                   help="where the companion's detections come from: the SITL's ETGOA frames (default), or the "
                        "standard OBSTACLE_DISTANCE ranges the SITL then also sends (as from a rover's lidar)")
    p.add_argument("--navigation", choices=("policy", "straight"), default=None,
                   help="how the rover drives to a goal, over the spec's: the SITL drives so and the companion's "
                        "rollouts assume the same (a mismatch is an experiment: run the two processes by hand)")



def main(args) -> int:
    args.spec = str(mission_specs.resolve(args.spec))
    spec = load_spec_or_report(args.spec)
    if spec is None:
        return 2
    from mission_specs.model.policies import spec_policies

    try:
        import mcap.writer  # noqa: F401 - refused here, in one line, rather than after the run
    except ImportError:
        from etgoa.records.mcap_format import MISSING

        print(f"etgoa run: {MISSING}", file=sys.stderr)
        return 2
    spec_policies(spec)  # train (or load) the goal policies once, before three processes want them
    out = Path(args.out)
    if args.out == DEFAULT_OUT:  # the default: each run gets a fresh record beside the last one
        n = 1
        while any((out / f).exists() for f in RECORD_FILES):
            n += 1
            out = Path(f"{DEFAULT_OUT}-{n}")
    used = [n for n in RECORD_FILES if (out / n).exists()]
    if used:  # appending one run's log to another's beside a new tlog made replay report false differences
        print(f"etgoa run: {out} already holds a record ({', '.join(used)}): give a new --out, or remove it",
              file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    onboard = free_port()
    gcs_url = args.gcs or f"udpout:127.0.0.1:{free_port()}"
    from etgoa_msgs.zenoh_config import embedded_router

    router = embedded_router()
    zenoh_ep = router.endpoint
    py = [sys.executable, "-m", "etgoa.cli"]
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    strategy = ["--strategy", args.strategy] if args.strategy else []
    companion_cmd = py + ["companion", args.spec, "--connect", f"udpin:127.0.0.1:{onboard}", "--seed", str(args.seed),
                          "--vehicle-id", args.vehicle_id, "--zenoh-mode", "client", "--zenoh-connect", zenoh_ep,
                          "--log", str(out / "assessments.jsonl"), "--quiet", "--sensing", args.sensing] + strategy
    navigation = ["--navigation", args.navigation] if args.navigation else []
    companion_cmd += navigation
    sitl_cmd = py + ["sitl", args.spec, "--companion", f"udpout:127.0.0.1:{onboard}", "--gcs", gcs_url,
                     "--seed", str(args.seed), "--speedup", str(args.speedup),
                     "--tlog", str(out / "sitl.tlog"), "--tlog-links", str(out / TLOG_LINKS)] + ([] if args.realtime else ["--lockstep"])
    sitl_cmd += navigation + (["--obstacle-distance"] if args.sensing == "obstacle" else [])
    delta = ",".join(f"{m}={d:g}" for m, d in spec.assessment.delta.items())
    gcs_cmd = py + ["gcs", "--zenoh-connect", zenoh_ep, "--vehicle", args.vehicle_id,
                    "--record", str(out / "feed.jsonl"), "--si-threshold", delta]
    print(f"[etgoa run] {spec.name}: seed {args.seed}, speedup {args.speedup:g}, "
          f"{'realtime' if args.realtime else 'lockstep'}; GCS stream {gcs_url}; zenoh {zenoh_ep}", flush=True)
    # what etgoa replay / plot need to know of this run besides its frames
    meta = {"spec": args.spec, "seed": args.seed, "strategy": args.strategy,
            "vehicle_id": args.vehicle_id, "lockstep": not args.realtime,
            "sensing": args.sensing, "navigation": args.navigation}
    (out / "run.json").write_text(json.dumps(meta) + "\n")
    from etgoa.records.recorder import RunRecorder, topics_summary

    for stale in (out / "sitl.tlog", out / TLOG_LINKS):  # the tail must not read a previous run's frames
        stale.unlink(missing_ok=True)
    recorder = RunRecorder(out / MCAP, router.session, "etgoa", args.vehicle_id, tlog=out / "sitl.tlog",
                           links=out / TLOG_LINKS, metadata=meta).start()
    procs: dict[str, subprocess.Popen] = {}
    t0 = time.monotonic()
    sitl_log = open(out / "sitl.log", "w")
    previous = {s: signal.signal(s, _raise_stopped) for s in STOP_SIGNALS}
    stopped_by = None
    try:
        procs["companion"] = subprocess.Popen(companion_cmd, env=env, stdout=subprocess.PIPE, text=True)
        procs["sitl"] = subprocess.Popen(sitl_cmd, env=env, stdout=subprocess.DEVNULL,
                                         stderr=sitl_log)
        if not args.no_view:
            procs["gcs"] = subprocess.Popen(gcs_cmd, env=env)
        try:
            comp_out, _ = procs["companion"].communicate(timeout=args.timeout)
        except subprocess.TimeoutExpired:
            print(f"[etgoa run] no outcome after {args.timeout:.0f} s; stopping", file=sys.stderr)
            return 1
        time.sleep(0.5)  # let the view show the last messages
    except (Stopped, KeyboardInterrupt) as e:
        stopped_by = e.args[0] if isinstance(e, Stopped) else "SIGINT"
    finally:
        # a second signal must not cut the cleanup short and orphan what is left; it is bounded (3 s each)
        for s in (*STOP_SIGNALS, signal.SIGINT):
            signal.signal(s, signal.SIG_IGN)
        for name in ("sitl", "gcs", "companion"):
            stop(procs.get(name), grace_s=3.0)
        sitl_log.close()
        failed = recorder.stop()
        router.close()
        for s, h in previous.items():
            signal.signal(s, h)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    write_layout(out)  # a partial record opens in Foxglove too
    if stopped_by is not None:
        meta.update(partial=True, stopped_by=stopped_by, after_s=round(time.monotonic() - t0, 1))
        (out / "run.json").write_text(json.dumps(meta) + "\n")
        print(f"[etgoa run] stopped by {stopped_by} after {time.monotonic() - t0:.1f} s; every child stopped; "
              f"record {out} is partial", file=sys.stderr)
        return 128 + int(getattr(signal, stopped_by, signal.SIGINT))
    if failed:
        print(f"[etgoa run] {out / MCAP}: recording stopped early ({failed})", file=sys.stderr)
    outcome = next((line for line in comp_out.splitlines() if line.startswith("outcome:")), "outcome: unknown")
    print(f"[etgoa run] {outcome_line(outcome, out / 'sitl.tlog', spec)} ({time.monotonic() - t0:.1f} s); "
          f"record {out}: {MCAP} with {topics_summary(recorder.counts)} (etgoa replay {out}; etgoa plot {out})")
    return procs["companion"].returncode


def write_layout(out: Path) -> None:
    """OUT/foxglove-layout.json for this record's vehicle, goals and marginals (docs/records.md)."""
    from etgoa.records.foxglove_layout import record_layout

    try:
        (out / LAYOUT).write_text(record_layout(out / MCAP) + "\n")
    except Exception as exc:  # noqa: BLE001 - a layout is a convenience: the run is recorded all the same
        print(f"[etgoa run] {out / LAYOUT} not written: {exc}", file=sys.stderr)


_OUTCOME = re.compile(r"^outcome: (\w+)(?: at (\S+))? after step (\d+), (\d+) assessments?(.*)$")


def outcome_line(companion_line: str, tlog: Path, spec) -> str:
    """The companion's outcome line told as it happened: where the rover ended and which goal it drove to.

    The companion says `broken at A1`, meaning its goal was A1; the vehicle's last frame in the
    tlog says where it broke. Falls back to the companion's words when either is missing.
    """
    m = _OUTCOME.match(companion_line)
    final = _last_frame(tlog)
    if m is None or final is None:
        return companion_line
    outcome, goal, step, n, rest = m.groups()
    where = f"({final.x:g},{final.y:g})"
    hits = f", {final.hits} crater hit{'s' if final.hits != 1 else ''}"
    if outcome == "delivered":
        text = f"delivered at {goal or '?'} {where} at step {step}{hits}"
    elif outcome == "broken":
        text = f"broke at {where} at step {step} on the way to {goal or '?'}{hits}"
    elif outcome == "not_delivered":
        text = f"not delivered: stopped at {where} at step {step} on the way to {goal or '?'}{hits}"
    else:
        return companion_line
    return f"outcome: {text}; {n} assessment{'' if n == '1' else 's'}{rest}"


def _last_frame(tlog: Path):
    """The vehicle's last ETGOA_SENSOR in the tlog (None without one)."""
    from etgoa.commands.tlog import TlogError, read_tlog

    last = None
    try:
        for r in read_tlog(tlog):
            if r.msg.get_type() == "ETGOA_SENSOR" and r.msg.get_srcComponent() == 1:
                last = r.msg
    except TlogError:
        return None
    return last
