"""A fleet in real time: N rovers at a real rover's pace through one zenoh router, measured.

For each fleet size, `etgoa fleet demo --rovers N --speedup RATE --episodes 0` runs as a real
process (lockstep: each rover steps at RATE steps/s, episode after episode, each episode's seed
its own) with its dashboard and gcs. A Python SSE client reads the dashboard's stream as the
page reads it with one rover selected (`/events?detail=rover1`). Once every rover has reported,
a window of DURATION seconds is measured:

- feed publish -> page update: SSE arrival minus the `time` the companion put in the message
  (one host, one clock), for every overview line and whole state received; p50 / p99 / max;
- messages lost: the dashboard's and the gcs's seq-gap counts (`missed`) summed over rovers;
- CPU (share of one core) and resident memory, from /proc every SAMPLE_S, of the router (the
  `etgoa fleet` process, which hosts it and only polls its children besides), the dashboard,
  the gcs, and the companions and SITLs (per process, mean over those alive);
- memory flat: the router's and dashboard's mean RSS over the window's last third against its
  first third (target within 10 %);
- every finished episode's outcome against the same seed run alone (in-process `run_episode`);
- steps per second per rover while driving, from the overview lines (restarts between episodes
  excluded).

    python -m bench.fleet_bench [--rovers 5 10 20] [--duration 600] [--rate 1] [--out out/fleet_bench.json]
    scripts/bench --only fleet          # 5, 10 and 20 rovers, 120 s each (opt-in: it is long)

Targets (fleet of 20): 0 lost, p99 < 100 ms, dashboard < 10 % of a core, router and dashboard
memory within 10 %, every outcome equal to its solo run. Writes a table, JSON and a PNG figure
(RSS over the window and latency per fleet size, with matplotlib when installed).
"""
from __future__ import annotations

import argparse
import http.client
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from etgoa.processes import children

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_S = 2.0
TARGETS = {"lost": 0, "p99_ms": 100.0, "dashboard_cpu": 0.10, "memory_ratio": 1.10}
TICK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


# ---- /proc: a process's CPU seconds, resident memory, children and role -------------------------

def cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK


def rss_mb(pid: int) -> float | None:
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE / 2**20
    except (OSError, IndexError, ValueError):
        return None


def role(pid: int) -> str | None:
    """companion | sitl | gcs | dashboard, from `python -m etgoa.cli ROLE ...`."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    return argv[3].decode() if len(argv) > 3 and argv[2] == b"etgoa.cli" else None


class Sampler:
    """Every SAMPLE_S: CPU share and RSS of the fleet process and of each child, by role."""

    def __init__(self, fleet_pid: int):
        self.fleet_pid = fleet_pid
        self.samples: list[dict] = []  # {"t", role: {"cpu": share of a core per process, "rss_mb": ..., "n"}}
        self._last: dict[int, tuple[float, float]] = {}  # pid -> (monotonic, cpu seconds)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "Sampler":
        self._sample()  # the baseline of every process's CPU
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(SAMPLE_S):
            self._sample()

    def _sample(self) -> None:
        now = time.monotonic()
        pids = {self.fleet_pid: "router"}
        pids.update({pid: role(pid) for pid in children(self.fleet_pid)})
        row: dict = {"t": now}
        for pid, name in pids.items():
            if name is None:
                continue
            cpu, rss = cpu_seconds(pid), rss_mb(pid)
            if cpu is None or rss is None:
                continue
            last = self._last.get(pid)
            self._last[pid] = (now, cpu)
            if last is None or now <= last[0]:
                continue  # a new process: its share counts from the next sample
            entry = row.setdefault(name, {"cpu": [], "rss_mb": []})
            entry["cpu"].append((cpu - last[1]) / (now - last[0]))
            entry["rss_mb"].append(rss)
        if len(row) > 1:
            self.samples.append(row)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


# ---- the page's stream --------------------------------------------------------------------------

class PageStream:
    """Reads /events?detail=rover1 as the page does: lags, steps per rover, missed, bytes per event."""

    def __init__(self, port: int, detail: str = "rover1"):
        self.lags: list[tuple[float, float]] = []  # (arrival monotonic, seconds since the feed's time)
        self.lines: dict[str, dict] = {}
        self.steps: dict[str, list[tuple[float, int]]] = {}  # vehicle -> (monotonic, step) per new step
        self.sizes: dict[str, list[int]] = {"summary": [], "vehicle": []}
        self.closed = False
        self._newest: dict[str, float] = {}  # vehicle -> the newest feed time seen
        self._conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        self._conn.request("GET", f"/events?detail={detail}")
        self._resp = self._conn.getresponse()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        event = None
        try:
            for raw in self._resp:
                if raw.startswith(b"event: "):
                    event = raw[7:].strip().decode()
                elif raw.startswith(b"data: "):
                    self._data(event, raw[6:])
        except (OSError, ValueError, http.client.HTTPException):
            pass
        self.closed = True

    def _data(self, event: str | None, data: bytes) -> None:
        now, mono = time.time(), time.monotonic()
        state = json.loads(data)
        if event == "fleet":
            for line in state.get("summaries", []):
                self.lines[line["vehicle"]] = line
                if isinstance(line.get("feed_time"), (int, float)):
                    self._newest[line["vehicle"]] = line["feed_time"]
            return
        if event not in self.sizes:
            return
        self.sizes[event].append(len(data))
        name, feed_time = state.get("vehicle"), state.get("feed_time")
        # the first event that carries a message's time is that message's page update; a later one
        # (its whole state after its line, a liveliness change, a missed count) is not a publish
        if isinstance(feed_time, (int, float)) and feed_time > self._newest.get(name, 0.0):
            self._newest[name] = feed_time
            self.lags.append((mono, now - feed_time))
        if event == "summary":
            self.lines[name] = state
            step = state.get("step")
            history = self.steps.setdefault(name, [])
            if isinstance(step, int) and (not history or history[-1][1] != step):
                history.append((mono, step))

    def close(self) -> None:
        try:
            self._conn.sock.shutdown(2)
        except (OSError, AttributeError):
            pass
        self._conn.close()


# ---- one fleet size -----------------------------------------------------------------------------

def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def driving_rate(history: list[tuple[float, int]], since: float) -> float | None:
    """Steps per second while driving: consecutive steps only (a restart or a gap is not driving)."""
    pairs = [(b[0] - a[0]) for a, b in zip(history, history[1:]) if a[0] >= since and b[1] == a[1] + 1]
    return len(pairs) / sum(pairs) if pairs and sum(pairs) > 0 else None


def measure(rovers: int, duration: float, rate: float, tmp: Path, seed: int = 1000, warmup_s: float = 600.0) -> dict:
    out = tmp / f"fleet-{rovers}"
    if out.exists():
        import shutil

        shutil.rmtree(out)
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    env.pop("ZENOH_CONFIG", None)
    log_path = tmp / f"fleet-{rovers}.out"
    log = open(log_path, "w")
    cmd = [sys.executable, "-m", "etgoa.cli", "fleet", "demo", "--rovers", str(rovers), "--episodes", "0",
           "--speedup", f"{rate:g}", "--seed", str(seed), "--http", "127.0.0.1:0", "--no-view", "--out", str(out)]
    fleet = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True)
    page = sampler = None
    load0 = os.getloadavg()
    try:
        port = _wait(lambda: (m := re.search(r"dashboard http://127\.0\.0\.1:(\d+)/", log_path.read_text()))
                     and int(m.group(1)), 120, fleet, "the dashboard's address")
        page = PageStream(port)
        t_start = time.monotonic()
        _wait(lambda: len(page.steps) == rovers, warmup_s, fleet, f"all {rovers} rovers driving")
        warmup = time.monotonic() - t_start
        time.sleep(5.0)  # the last companions' first assessments: not the steady state
        sampler = Sampler(fleet.pid).start()
        t0 = time.monotonic()
        lags_before, sizes_before = len(page.lags), {k: len(v) for k, v in page.sizes.items()}
        missed_before = sum(line.get("missed") or 0 for line in page.lines.values())
        while time.monotonic() - t0 < duration:
            if fleet.poll() is not None:
                raise RuntimeError(f"etgoa fleet exited early: {log_path.read_text()[-2000:]}")
            time.sleep(1.0)
        t1 = time.monotonic()
        sampler.stop()
        lags = [lag for mono, lag in page.lags[lags_before:] if t0 <= mono <= t1]
        missed_dashboard = sum(line.get("missed") or 0 for line in page.lines.values()) - missed_before
        rates = [r for r in (driving_rate(page.steps.get(f"rover{k}", []), t0) for k in range(1, rovers + 1))
                 if r is not None]
        sizes = {k: v[sizes_before[k]:] for k, v in page.sizes.items()}
        stream_closed = page.closed
    finally:
        if page is not None:
            page.close()
        if sampler is not None:
            sampler.stop()
        if fleet.poll() is None:
            fleet.send_signal(signal.SIGTERM)
        try:
            fleet.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(fleet.pid, signal.SIGKILL)
            fleet.wait(10)
        log.close()
    text = log_path.read_text()
    gcs = re.findall(r"etgoa gcs: \d+ vehicles; feed messages missed \(seq gaps\): (.*)", text)
    missed_gcs = sum(int(n) for n in re.findall(r" (\d+)(?:,|$)", gcs[-1])) if gcs else None
    return {"rovers": rovers, "rate_steps_s": rate, "warmup_s": round(warmup, 1), "window_s": round(t1 - t0, 1),
            "load_average_before": load0, "load_average_after": os.getloadavg(),
            "latency_ms": {"n": len(lags), **{k: _ms(percentile(lags, q)) for k, q in (("p50", .5), ("p99", .99))},
                           "max": _ms(max(lags) if lags else None)},
            "lost": {"dashboard": missed_dashboard, "gcs_whole_run": missed_gcs, "stream_closed": stream_closed},
            "steps_per_s_per_rover": {"n": len(rates), "mean": _mean(rates), "min": min(rates) if rates else None},
            "events": {k: {"n": len(v), "mean_bytes": _mean(v), "max_bytes": max(v) if v else None}
                       for k, v in sizes.items()},
            "processes": _processes(sampler.samples if sampler else []),
            "rss_series": _series(sampler.samples if sampler else [], t0),
            "outcomes": _outcomes(out / "fleet.jsonl")}


def _wait(predicate, timeout: float, proc: subprocess.Popen, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        if proc.poll() is not None:
            raise RuntimeError(f"etgoa fleet exited while waiting for {what}")
        time.sleep(0.2)
    raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}")


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1000, 2)


def _mean(values) -> float | None:
    values = list(values)
    return sum(values) / len(values) if values else None


def _processes(samples: list[dict]) -> dict:
    """Per role: mean CPU share per process, mean RSS, and (router, dashboard) first vs last third."""
    out = {}
    roles = sorted({name for row in samples for name in row if name != "t"})
    third = max(1, len(samples) // 3)
    for name in roles:
        rows = [row[name] for row in samples if name in row]
        cpu = [sum(r["cpu"]) / len(r["cpu"]) for r in rows]
        rss = [sum(r["rss_mb"]) / len(r["rss_mb"]) for r in rows]
        entry = {"cpu_core": _mean(cpu), "cpu_core_max": max(cpu) if cpu else None, "rss_mb": _mean(rss),
                 "processes": max(len(r["cpu"]) for r in rows) if rows else 0}
        if len(samples) >= 3:
            first = _mean(sum(row[name]["rss_mb"]) for row in samples[:third] if name in row)
            last = _mean(sum(row[name]["rss_mb"]) for row in samples[-third:] if name in row)
            entry.update(rss_first_third_mb=first, rss_last_third_mb=last,
                         rss_ratio=(last / first) if first and last else None)
        out[name] = entry
    return out


def _series(samples: list[dict], t0: float) -> dict:
    return {name: [[round(row["t"] - t0, 1), round(sum(row[name]["rss_mb"]), 1)] for row in samples if name in row]
            for name in ("router", "dashboard")}


def _outcomes(record: Path) -> dict:
    """Every finished episode (not cut by the stop) against its seed run alone, in-process."""
    from mission_specs import load_spec, resolve
    from mission_specs.model.policies import spec_policies
    from etgoa.fleet_rovers import solo_outcome

    done = [json.loads(line) for line in record.read_text().splitlines()] if record.exists() else []
    spec = load_spec(resolve("demo"))
    policies = spec_policies(spec)
    differ = [{"vehicle": r["vehicle"], "seed": r["seed"], "fleet": r["result"], "solo": solo}
              for r in done if (solo := solo_outcome(spec, policies, r["seed"])) != r["result"]]
    kinds: dict = {}
    for r in done:
        kind = r["result"]["outcome"] if r["result"] else "none"
        kinds[kind] = kinds.get(kind, 0) + 1
    return {"finished": len(done), "equal_to_solo": len(done) - len(differ), "differ": differ[:20], "kinds": kinds}


# ---- report -------------------------------------------------------------------------------------

def verdict(result: dict) -> dict:
    procs = result["processes"]
    dash, router = procs.get("dashboard", {}), procs.get("router", {})
    ratios = [e.get("rss_ratio") for e in (dash, router)]
    flat = all(r is not None and abs(r - 1.0) <= TARGETS["memory_ratio"] - 1.0 for r in ratios)
    p99 = result["latency_ms"]["p99"]
    o = result["outcomes"]
    return {"lost_0": result["lost"]["dashboard"] == 0 and (result["lost"]["gcs_whole_run"] or 0) == 0,
            "p99_under_100ms": p99 is not None and p99 < TARGETS["p99_ms"],
            "dashboard_under_10pct": (dash.get("cpu_core") or 1.0) < TARGETS["dashboard_cpu"],
            "memory_flat": flat, "outcomes_equal": o["finished"] > 0 and o["equal_to_solo"] == o["finished"],
            "real_time": (result["steps_per_s_per_rover"]["min"] or 0) >= 0.95 * result["rate_steps_s"]}


def table(results: list[dict]) -> str:
    f = lambda v, d=1: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
    head = ("rovers", "window s", "steps/s min", "p50 ms", "p99 ms", "max ms", "lost dash/gcs", "router cpu%",
            "dash cpu%", "gcs cpu%", "comp cpu%", "router MB (x)", "dash MB (x)", "comp MB", "outcomes =solo")
    rows = [head]
    for r in results:
        p = r["processes"]
        g = lambda name, key: p.get(name, {}).get(key)  # noqa: E731
        pct = lambda name: f(None if g(name, "cpu_core") is None else 100 * g(name, "cpu_core"))  # noqa: E731
        mem = lambda name: f"{f(g(name, 'rss_last_third_mb'), 0)} ({f(g(name, 'rss_ratio'), 3)})"  # noqa: E731
        rows.append((str(r["rovers"]), f(r["window_s"], 0), f(r["steps_per_s_per_rover"]["min"], 2),
                     f(r["latency_ms"]["p50"]), f(r["latency_ms"]["p99"]), f(r["latency_ms"]["max"]),
                     f"{r['lost']['dashboard']}/{r['lost']['gcs_whole_run']}", pct("router"), pct("dashboard"),
                     pct("gcs"), pct("companion"), mem("router"), mem("dashboard"), f(g("companion", "rss_mb"), 0),
                     f"{r['outcomes']['equal_to_solo']}/{r['outcomes']['finished']}"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in rows)


def figure(results: list[dict], path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, (mem, lat) = plt.subplots(1, 2, figsize=(11, 4))
    for r in results:
        for name, style in (("router", "-"), ("dashboard", "--")):
            series = r["rss_series"].get(name) or []
            if series:
                mem.plot([s[0] for s in series], [s[1] for s in series], style, label=f"{name}, {r['rovers']} rovers")
    mem.set_xlabel("seconds into the window")
    mem.set_ylabel("resident memory (MB)")
    mem.set_title("router and dashboard memory")
    mem.legend(fontsize=7)
    xs = [r["rovers"] for r in results]
    for key, marker in (("p50", "o"), ("p99", "s"), ("max", "^")):
        lat.plot(xs, [r["latency_ms"][key] for r in results], marker=marker, label=key)
    lat.axhline(TARGETS["p99_ms"], color="grey", linestyle=":", label="p99 target")
    lat.set_xlabel("rovers")
    lat.set_ylabel("feed publish -> page stream (ms)")
    lat.set_title("latency to the dashboard's stream")
    lat.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(report: dict | None = None, sizes=(5, 10, 20), duration: float = 120.0, rate: float = 1.0,
        tmp: Path | None = None) -> dict:
    """Measure each fleet size in turn; `report["fleet"]` gets the results when a report is given."""
    tmp = tmp or ROOT / "out" / "fleet_bench"
    tmp.mkdir(parents=True, exist_ok=True)
    results = []
    for n in sizes:
        print(f"[fleet bench] {n} rovers, {duration:.0f} s at {rate:g} steps/s ...", file=sys.stderr, flush=True)
        result = measure(n, duration, rate, tmp)
        result["targets_met"] = verdict(result)
        results.append(result)
    summary = {"cores": os.cpu_count(), "duration_s": duration, "rate_steps_s": rate, "targets": TARGETS,
               "results": results}
    if report is not None:
        report["fleet"] = summary
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.fleet_bench", description=__doc__.split("\n", 1)[0])
    parser.add_argument("--rovers", type=int, nargs="+", default=[5, 10, 20], help="fleet sizes (default 5 10 20)")
    parser.add_argument("--duration", type=float, default=120.0, help="seconds measured per size (the issue: 600)")
    parser.add_argument("--rate", type=float, default=1.0, help="steps per second per rover (default 1)")
    parser.add_argument("--out", default=str(ROOT / "out" / "fleet_bench.json"))
    args = parser.parse_args(argv)
    summary = run(None, args.rovers, args.duration, args.rate)
    print(table(summary["results"]))
    for r in summary["results"]:
        missing = [k for k, ok in r["targets_met"].items() if not ok]
        print(f"  {r['rovers']} rovers: load average {r['load_average_before'][0]:.2f} before, "
              f"{r['load_average_after'][0]:.2f} after; events to the page: summary mean "
              f"{r['events']['summary']['mean_bytes'] or 0:.0f} B, whole state mean "
              f"{r['events']['vehicle']['mean_bytes'] or 0:.0f} B; outcomes {r['outcomes']['kinds']}; "
              f"targets {'all met' if not missing else 'missed: ' + ', '.join(missing)}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=2) + "\n")
    png = figure(summary["results"], out.with_suffix(".png"))
    print(f"  written {out}" + (f" and {png}" if png else ""))
    return 0 if all(all(r["targets_met"].values()) for r in summary["results"]) else 1


if __name__ == "__main__":
    sys.exit(main())
