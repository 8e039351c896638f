"""Dashboard cost: the CPU `etgoa dashboard` adds at 10 steps/s of feed traffic, and feed-to-page latency.

One zenoh router process and one publisher process (a `Feed` sending what a companion sends at
10 steps/s: telemetry with the detections in view every step, an assessment, a belief map and
an event every 10 steps) run throughout. Each round measures a window without the dashboard
(the baseline) and then one with `etgoa dashboard` running and one page reading its event
stream (a Python SSE client standing in for the browser, so the figure is the server's). CPU:
the dashboard process's own user+system time (/proc/<pid>/stat) over the window, as a share of
one core, and the host's busy share (/proc/stat, all cores) with minus without. Latency: the
SSE client's arrival time minus the `time` the publisher put in the message (one host, one
clock), so it covers zenoh, the fold, the encode and the HTTP stream.

    python -m bench.dashboard_bench [--seconds 15] [--rounds 2] [--pages 1] [--browser] [--out out/dashboard_bench.json]

`--pages N` opens N - 1 more pages (raw sockets reading /events, drained by one thread) beside
the measuring one: the server's cost of many readers, and how many it refuses past its limit.

`--browser` adds a last window, after the CPU ones (a browser's CPU is not the server's), with
headless Chromium on the page: its `window.etgoaLatency` (feed put -> event handled in the page).

Targets: dashboard CPU <= 5 % of one core, latency p95 <= 100 ms.
"""
from __future__ import annotations

import argparse
import http.client
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_CPU = 0.05
TARGET_P95_S = 0.100
RATE_HZ = 10.0

PUBLISHER = r"""
import math, random, signal, sys, threading, time
from etgoa_msgs import feed_schema as fs
from companion.feed import Feed
from etgoa_msgs.zenoh_config import make_config
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
rate = float(sys.argv[2])
feed = Feed(make_config("client", connect=[sys.argv[1]]), "bench")
rng = random.Random(0)
hazards = [[rng.uniform(0, 50), rng.uniform(0, 50), 2.0, rng.randint(0, 1)] for _ in range(120)]
goals = ("A1", "A2", "A3")
step, x, y, t0 = 0, 10, 10, time.monotonic()
while not stop.is_set():
    if step % 10 == 0:
        conf = [rng.random() for _ in goals]
        feed.publish_assessment({"step": step, "trigger": "surprise", "si": {"craters": 0.01, "dust": 0.3},
            "goals": [{"name": g, "confidence": c, "label": "likely", "success_probability": c,
                       "outcomes": {"delivered": {"p": c}}} for g, c in zip(goals, conf)],
            "chosen": "A1", "goal_changed": False, "rollouts": 1000, "compute_ms": 40.0})
        feed.publish_belief(fs.belief_payload(step, hazards))
        feed.publish_event("goal_changed", {"step": step, "from": "A2", "to": "A1"})
    x, y = (x + rng.choice((-1, 0, 1))) % 50, (y + rng.choice((-1, 0, 1))) % 50
    seen = [h for h in hazards if math.hypot(h[0] - x, h[1] - y) <= h[2] + 10]
    feed.publish_telemetry({"step": step, "x": x, "y": y, "lat": 40.0, "lon": -105.0, "craters": 2, "dust": 1,
        "hits": 0, "si": {"craters": rng.random(), "dust": rng.random()}, "mode": "AUTO", "mission_item": 1,
        "goal": "A1", "confidence": conf[0], "seen": fs.hazard_list(seen)})
    step += 1
    stop.wait(max(0.0, t0 + step / rate - time.monotonic()))
feed.close()
"""

ROUTER = r"""
import signal, sys, threading
from etgoa_msgs.zenoh_config import make_config, open_session
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
session = open_session(make_config("router", listen=[sys.argv[1]]))
stop.wait()
session.close()
"""


def host_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all cores, from the first line of /proc/stat."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return sum(fields) - idle, sum(fields)


def proc_cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def start(args: list[str], log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", MAVLINK20="1")
    return subprocess.Popen([sys.executable, *args], cwd=ROOT, env=env, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class SseClient:
    """Reads /events and keeps (arrival - feed_time) for every `vehicle` event."""

    def __init__(self, host: str, port: int):
        self.lags: list[float] = []
        self.events = 0
        self._conn = http.client.HTTPConnection(host, port, timeout=30)
        self._conn.request("GET", "/events")
        self._resp = self._conn.getresponse()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        event = None
        try:
            for raw in self._resp:
                line = raw.decode().rstrip("\n")
                if line.startswith("event: "):
                    event = line[7:]
                elif line.startswith("data: ") and event == "vehicle":
                    now = time.time()
                    state = json.loads(line[6:])
                    self.events += 1
                    if state.get("vehicle") == "bench" and isinstance(state.get("feed_time"), float):
                        self.lags.append(now - state["feed_time"])
        except (OSError, ValueError, http.client.HTTPException):
            pass

    def close(self) -> None:
        try:
            self._conn.sock.shutdown(2)
        except (OSError, AttributeError):
            pass
        self._conn.close()


class Drainers:
    """`n` more pages on /events: sockets that read and discard, all from one thread (cheap here, so
    the figures are the server's). Counts the pages the server answered with its event stream."""

    def __init__(self, host: str, port: int, n: int):
        import selectors
        import socket

        self.sel = selectors.DefaultSelector()
        self.socks, self.opened, self.streaming, self.closed = [], 0, set(), 0
        for _ in range(n):
            try:
                s = socket.create_connection((host, port), timeout=5)
            except OSError:
                continue
            s.sendall(f"GET /events HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode())
            s.setblocking(False)
            self.sel.register(s, selectors.EVENT_READ)
            self.socks.append(s)
            self.opened += 1
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for key, _ in self.sel.select(0.2):
                try:
                    data = key.fileobj.recv(65536)
                except OSError:
                    data = b""
                if data:
                    if b"text/event-stream" in data:
                        self.streaming.add(key.fileobj.fileno())
                else:  # refused (closed at once) or dropped later
                    self.sel.unregister(key.fileobj)
                    self.closed += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        for s in self.socks:
            s.close()


def window(seconds: float, pid: int | None = None) -> dict:
    busy0, total0 = host_busy()
    cpu0 = proc_cpu(pid) if pid else 0.0
    t0 = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - t0
    busy1, total1 = host_busy()
    out = {"host_busy": (busy1 - busy0) / max(1, total1 - total0), "wall_s": wall}
    if pid:
        out["dashboard_cpu_core"] = (proc_cpu(pid) - cpu0) / wall
    return out


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def browser_lags(url: str, seconds: float) -> list[float]:
    """Feed put -> handled in headless Chromium, seconds, over `seconds` (needs selenium + chromium)."""
    import shutil

    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        options.add_argument(arg)
    driver = webdriver.Chrome(options=options, service=Service(shutil.which("chromedriver")))
    try:
        driver.get(url)
        time.sleep(3.0)  # first load and snapshot: not the steady state
        skip = driver.execute_script("return window.etgoaLatency.length")
        time.sleep(seconds)
        return list(driver.execute_script("return window.etgoaLatency")[skip:])
    finally:
        driver.quit()


def run(seconds: float = 15.0, rounds: int = 2, tmp: Path | None = None, browser: bool = False,
        pages: int = 1) -> dict:
    from etgoa_msgs.ports import free_tcp_endpoint

    tmp = tmp or ROOT / "out" / "dashboard_bench"
    tmp.mkdir(parents=True, exist_ok=True)
    endpoint = free_tcp_endpoint()
    router = start(["-c", ROUTER, endpoint], tmp / "router.out")
    time.sleep(1.0)
    publisher = start(["-c", PUBLISHER, endpoint, str(RATE_HZ)], tmp / "publisher.out")
    baselines, withs, lags, events, in_browser, crowd = [], [], [], 0, [], []
    try:
        time.sleep(3.0)  # the publisher's imports and session
        for round_ in range(rounds):
            baselines.append(window(seconds))
            dash = start(["-m", "etgoa.cli", "dashboard", "--zenoh-connect", endpoint, "--http", "127.0.0.1:0"],
                         tmp / "dashboard.out")
            try:
                url = None
                for _ in range(300):
                    found = re.search(r"http://127\.0\.0\.1:(\d+)/", (tmp / "dashboard.out").read_text())
                    if found:
                        url = int(found.group(1))
                        break
                    time.sleep(0.1)
                if url is None:
                    raise RuntimeError("the dashboard did not start: " + (tmp / "dashboard.out").read_text())
                client = SseClient("127.0.0.1", url)
                others = Drainers("127.0.0.1", url, pages - 1) if pages > 1 else None
                time.sleep(3.0)  # startup, status query, first events: not the steady state
                skip = len(client.lags)
                withs.append(window(seconds, dash.pid))
                lags.extend(client.lags[skip:])
                events += client.events
                client.close()
                if others is not None:
                    crowd.append({"opened": others.opened, "streaming": len(others.streaming),
                                  "closed_by_server": others.closed})
                    others.close()
                if browser and round_ == rounds - 1:
                    in_browser = browser_lags(f"http://127.0.0.1:{url}/", seconds)
            finally:
                stop(dash)
    finally:
        stop(publisher)
        stop(router)
    base = sum(w["host_busy"] for w in baselines) / len(baselines)
    with_ = sum(w["host_busy"] for w in withs) / len(withs)
    dash_cpu = sum(w["dashboard_cpu_core"] for w in withs) / len(withs)
    cores = os.cpu_count() or 1
    p95 = percentile(lags, 0.95)
    return {"rate_hz": RATE_HZ, "seconds_per_window": seconds, "rounds": rounds, "cores": cores,
            "baseline_host_busy": base, "with_dashboard_host_busy": with_,
            "host_added_core": (with_ - base) * cores,
            "dashboard_cpu_core": dash_cpu, "target_cpu_core": TARGET_CPU,
            "cpu_ratio_to_target": dash_cpu / TARGET_CPU,
            "latency_s": {"n": len(lags), "p50": percentile(lags, 0.5), "p95": p95, "p99": percentile(lags, 0.99),
                          "max": max(lags) if lags else None},
            "target_p95_s": TARGET_P95_S, "p95_ratio_to_target": None if p95 is None else p95 / TARGET_P95_S,
            "browser_latency_s": None if not browser else {
                "n": len(in_browser), "p50": percentile(in_browser, 0.5), "p95": percentile(in_browser, 0.95),
                "p99": percentile(in_browser, 0.99), "max": max(in_browser) if in_browser else None},
            "sse_events": events, "load_average": os.getloadavg(),
            "pages": pages, "other_pages": crowd,
            "windows": {"baseline": baselines, "with": withs}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seconds", type=float, default=15.0, help="length of each measuring window")
    parser.add_argument("--rounds", type=int, default=2, help="baseline/with pairs")
    parser.add_argument("--browser", action="store_true", help="also measure in headless Chromium")
    parser.add_argument("--pages", type=int, default=1, help="pages reading the event stream (one measures)")
    parser.add_argument("--out", default=str(ROOT / "out" / "dashboard_bench.json"))
    args = parser.parse_args(argv)
    result = run(args.seconds, args.rounds, browser=args.browser, pages=args.pages)
    lat = result["latency_s"]
    ms = lambda v: "-" if v is None else f"{v * 1000:.1f} ms"  # noqa: E731
    print(f"dashboard at {result['rate_hz']:.0f} steps/s ({result['rounds']} x {result['seconds_per_window']:.0f} s "
          f"windows, load average {result['load_average'][0]:.2f}, {result['pages']} pages)")
    for c in result["other_pages"]:
        print(f"  other pages: {c['opened']} opened, {c['streaming']} served the event stream, "
              f"{c['closed_by_server']} closed by the server")
    print(f"  dashboard process CPU {result['dashboard_cpu_core'] * 100:.2f} % of one core "
          f"(target {TARGET_CPU * 100:.0f} %, ratio {result['cpu_ratio_to_target']:.2f})")
    print(f"  host busy {result['baseline_host_busy'] * 100:.1f} % without, {result['with_dashboard_host_busy'] * 100:.1f} % "
          f"with (+{result['host_added_core'] * 100:.1f} % of one core, SSE client included; noisy when others run)")
    ratio = result["p95_ratio_to_target"]
    print(f"  feed put -> SSE client: n {lat['n']}, p50 {ms(lat['p50'])}, p95 {ms(lat['p95'])}, p99 {ms(lat['p99'])}, "
          f"max {ms(lat['max'])} (target p95 {TARGET_P95_S * 1000:.0f} ms, ratio {'-' if ratio is None else f'{ratio:.2f}'})")
    if result["browser_latency_s"]:
        b = result["browser_latency_s"]
        print(f"  feed put -> handled in Chromium: n {b['n']}, p50 {ms(b['p50'])}, p95 {ms(b['p95'])}, "
              f"p99 {ms(b['p99'])}, max {ms(b['max'])}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(f"  written {args.out}")
    ok = result["dashboard_cpu_core"] <= TARGET_CPU and lat["p95"] is not None and lat["p95"] <= TARGET_P95_S
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
