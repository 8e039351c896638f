"""Companion speed over MAVLink (scripts/bench calls `run`), each figure beside a same-run baseline.

  per_step        companion processing per step without a trigger, from the frame complete to the
                  lockstep ack handed to the socket (position filter, Observation, core.update,
                  telemetry on zenoh, ack), over lockstep episodes of demo.toml with a real SITL
                  process and a real `etgoa gcs` subscribed to the feed; also its CPU time (the
                  thread's, to the frame's end with the telemetry after the ack, and to the ack), and the
                  wall time including the ack's sendto (on loopback that call wakes the waiting
                  SITL, which on a busy 2-core machine often runs first: a context switch that is
                  the scheduler's, not the companion's work). Baseline: `core.update` alone,
                  in-process, same episodes.
  mission         telemetry-to-new-mission latency on a trigger that changes the goal: from the
                  arrival of the frame's last datagram to MISSION_ACK + COMMAND_ACK + MISSION_CURRENT
                  confirmed, at the spec's 1000 rollouts. Baseline: the assessment alone (compute_ms).
  cpu             the companion process's CPU share at 10 steps per second: a real-time SITL at
                  speedup 10 and `etgoa companion` as its own process (with its zenoh feed and a gcs),
                  user + system time from /proc over the episode; also its resident memory (VmRSS
                  when the vehicle arms and at the end, VmHWM its peak so far). Baselines: the SITL process over
                  the same interval, and the in-process core's time for the same episode.

    python -m bench.agent_bench [--episodes N] [--steps 10000] [--skip-cpu] [--stages]

  per_step is also given from the arrival of the datagram that completed the frame (read by the
  link, so including its decoding and routing) to the ack: issue 19's "frame in to decision out".
  `--stages` splits it (StageProbe) and prints the slowest 1 % of the plain steps stage by stage.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from etgoa_msgs.ports import free_port as _free_port
from etgoa.processes import memory_kib
from etgoa.processes import stop as _stop

os.environ.setdefault("MAVLINK20", "1")

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "mission_specs" / "demo.toml"
TARGET_STEP_P99_MS = 2.0
ISSUE19_STEP_P99_MS = 1.0  # issue 19: p99 <= 1 ms, and no plain step over 10 ms in a 10,000-step run
ISSUE19_STEP_MAX_MS = 10.0
TARGET_MISSION_P95_MS = 100.0


def _pct(values, q) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def latency_summary(values) -> dict:
    """Durations in seconds summarized in ms as the reports give them: n, p50, p95, p99, max (None when empty)."""
    v = np.asarray(values, float) * 1e3
    return {"n": int(v.size), "p50_ms": _pct(v, 50), "p95_ms": _pct(v, 95), "p99_ms": _pct(v, 99),
            "max_ms": float(v.max()) if v.size else None}



def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _gcs_process(endpoint: str) -> subprocess.Popen:
    """A real ground station on the feed (its output is not needed, only its subscription)."""
    return subprocess.Popen([sys.executable, "-m", "etgoa.cli", "gcs", "--zenoh-connect", endpoint, "--json"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, MAVLINK20="1"))




class StepTimer:
    """Companion hooks (companion.live.actions, episode_run) that time each step: the product keeps no figures.

    step_log: per step (step, wall s, wall s until the ack's sendto, CPU s of this thread,
    assessed, goal changed); mission_latency: (step, seconds from the frame's arrival to the
    mission confirmed); from_arrival: per step, seconds from the arrival of the datagram that
    completed the frame (read by the link, before its decoding) to the ack handed to the socket.
    """

    def __init__(self, probe: StageProbe | None = None, cpu: bool = True):
        self.probe = probe
        # the thread's CPU clock is a system call, inside the measured window; on a loaded machine
        # such a call is where the scheduler takes the CPU away (see `--no-cpu-clock`)
        self._cpu = time.thread_time if cpu else _no_clock
        self.step_log: list[tuple] = []
        self.mission_latency: list[tuple] = []
        self.from_arrival: list[float] = []
        self._t0 = self._c0 = self._ack_at = self._ack_cpu = self._arrived = 0.0
        self.cpu_to_ack: list[float] = []

    def frame_started(self, step: int, arrived: float = 0.0) -> None:
        self._t0, self._c0, self._ack_at = time.perf_counter(), self._cpu(), 0.0
        self._arrived = arrived or self._t0
        if self.probe is not None:
            self.probe.frame_started(arrived)

    def ack(self, step: int) -> None:
        self._ack_at = time.perf_counter()
        self._ack_cpu = self._cpu()

    def mission_confirmed(self, step: int, arrived: float) -> None:
        self.mission_latency.append((step, time.perf_counter() - (arrived or self._t0)))

    def frame_done(self, step: int, assessed: bool, goal_changed: bool) -> None:
        t1 = time.perf_counter()
        before_ack = (self._ack_at if self._ack_at >= self._t0 else t1) - self._t0
        self.from_arrival.append(before_ack + self._t0 - self._arrived)
        cpu = self._cpu() - self._c0
        self.step_log.append((step, t1 - self._t0, before_ack, cpu, assessed, goal_changed))
        self.cpu_to_ack.append((self._ack_cpu if self._ack_at >= self._t0 else self._cpu()) - self._c0)
        if self.probe is not None:
            self.probe.frame_done(not (assessed or goal_changed), self._ack_at if self._ack_at >= self._t0 else t1, cpu)


def _no_clock() -> float:
    return 0.0


def wall_clock_in_core() -> None:
    """Experiment (`--core-wall-clock`): the core's two CPU-time reads per update (process_time,
    for its watch_cpu_ms) read the wall clock instead, in this process only, to measure what those
    system calls cost the step on a loaded machine. The product is not changed by it."""
    import types

    import companion.core as core
    core.time = types.SimpleNamespace(**{**vars(time), "process_time": time.perf_counter})


class StageProbe:
    """`--stages`: where each step's time goes, from the datagram's read to the ack (bench only: the
    companion's classes are wrapped for the run and restored after; the product keeps no figures).

    Per plain step, ms from the read of the datagram that completed the frame: `decoded` (its
    decode_datagram returned), `received` (the link's receive() that read it returned), `routed`
    (the router took the completing record), `frame` (the episode run's frame hook), `core0` /
    `core1` (core.update), `act` (the step's work began), `ack` (the ack's hand-off); also the
    records the same receive() returned, the thread's CPU time of the step and of core.update, and
    the collections the cyclic GC ran during the step.
    """

    STAGES = ("decoded", "received", "routed", "frame", "core0", "core1", "act", "ack")

    def __init__(self, cpu: bool = True):
        self.cpu = cpu
        self.marks: dict[str, float] = {}
        self.by_read: dict[float, float] = {}  # arrived -> decode end
        self.last_receive = (0.0, 0)  # end, records
        self.gc_runs = 0
        self.rows: list[tuple] = []
        self._saved = []

    def _wrap(self, cls, name, before=None, after=None):
        orig = getattr(cls, name)

        def wrapper(*a, **k):
            if before:
                before(*a)
            r = orig(*a, **k)
            if after:
                after(r, *a)
            return r
        setattr(cls, name, wrapper)
        self._saved.append((cls, name, orig))

    def install(self) -> None:
        import gc

        from companion.core import EtGoaCore
        from companion.live.actions import Actions
        from companion.live.router import Router
        from etgoa_msgs.mavlink.links import UdpLink
        pc = time.perf_counter

        def decoded(r, link, data, arrived=None):
            if arrived is not None:
                self.by_read[arrived] = pc()

        def received(r, link, *a):
            self.last_receive = (pc(), len(r))
        self._wrap(UdpLink, "decode_datagram", after=decoded)
        self._wrap(UdpLink, "receive", after=received)
        self._wrap(Router, "on_message", before=lambda router, rec: self.marks.__setitem__("routed", pc()))
        tt = time.thread_time if self.cpu else _no_clock

        def core0(core, obs):
            self.marks["core0"], self.marks["core_cpu0"] = pc(), tt()

        def core1(r, core, obs):
            self.marks["core1"], self.marks["core_cpu"] = pc(), tt() - self.marks["core_cpu0"]
        self._wrap(EtGoaCore, "update", before=core0, after=core1)
        self._wrap(Actions, "act", before=lambda actions, ep, w: self.marks.__setitem__("act", pc()))
        self._gc_cb = lambda phase, info: setattr(self, "gc_runs", self.gc_runs + (phase == "start"))
        gc.callbacks.append(self._gc_cb)

    def uninstall(self) -> None:
        import gc
        for cls, name, orig in reversed(self._saved):
            setattr(cls, name, orig)
        self._saved.clear()
        gc.callbacks.remove(self._gc_cb)

    def frame_started(self, arrived: float) -> None:
        self.marks["frame"] = time.perf_counter()
        self._routed, self._gc0 = self.marks.get("routed", 0.0), self.gc_runs
        self._arrived = arrived
        self._receive = self.last_receive
        for k in ("core0", "core1", "act", "core_cpu"):
            self.marks.pop(k, None)

    def frame_done(self, plain: bool, ack_at: float, cpu_s: float) -> None:
        a = self._arrived
        if plain and a:
            m = dict(self.marks, routed=self._routed, ack=ack_at, decoded=self.by_read.get(a, 0.0),
                     received=self._receive[0])
            self.rows.append(tuple((m.get(k) or a) * 1e3 - a * 1e3 for k in self.STAGES)
                             + (cpu_s * 1e3, self.marks.get("core_cpu", 0.0) * 1e3, self._receive[1],
                                self.gc_runs - self._gc0))
        self.by_read.clear()

    def report(self, out=sys.stderr) -> dict:
        """The stage split of the median steps and of the slowest 1 %, and those steps one by one."""
        if not self.rows:
            return {}
        rows = np.asarray(self.rows)
        total = rows[:, 7]  # read -> ack
        order = np.argsort(total)
        slow = order[-max(1, len(order) // 100):]
        mid = order[len(order) // 4: 3 * len(order) // 4]
        cols = list(self.STAGES) + ["cpu", "core_cpu", "records", "gc"]

        def deltas(sel):  # mean time in each stage (from the previous mark)
            marks = rows[sel][:, :8]
            d = np.diff(np.concatenate([np.zeros((len(marks), 1)), marks], axis=1), axis=1)
            return {k: round(float(v), 3) for k, v in zip(self.STAGES, d.mean(axis=0))}
        split = {"steps": len(rows), "middle_half_ms": deltas(mid), "slowest_1pct_ms": deltas(slow),
                 "slowest_1pct_cpu_ms": round(float(rows[slow][:, 8].mean()), 3),
                 "middle_half_cpu_ms": round(float(rows[mid][:, 8].mean()), 3),
                 "slowest_1pct_core_cpu_ms": round(float(rows[slow][:, 9].mean()), 3),
                 "middle_half_core_cpu_ms": round(float(rows[mid][:, 9].mean()), 3)}
        print("slowest 1 % of plain steps, ms from the datagram's read (cumulative):", file=out)
        print("  " + " ".join(f"{c:>8}" for c in cols), file=out)
        for i in slow:
            print("  " + " ".join(f"{v:8.3f}" if j < 10 else f"{int(v):8d}" for j, v in enumerate(rows[i])), file=out)
        return split


def in_process_updates(spec, policies, strategy: str, seed: int) -> tuple[list[tuple[float, bool]], float]:
    """The in-process episode with each core.update timed: [(seconds, assessed)], total core seconds."""
    from companion.core import new_core
    from mission_specs.model.agent_view import AgentView
    from sitl_sim.world import DeliveryWorld

    world = DeliveryWorld(spec, policies)
    obs = world.reset(seed)
    core = new_core(AgentView.of(spec), policies, strategy, seed)
    t0 = time.perf_counter()
    dec = core.reset(obs, world.initial_hazards)
    total = time.perf_counter() - t0
    out = []
    for _ in range(spec.episode.steps):
        obs = world.step(dec.goal)
        if obs.reached or obs.broken:
            break
        t0 = time.perf_counter()
        dec = core.update(obs)
        dt = time.perf_counter() - t0
        total += dt
        out.append((dt, dec.assessment is not None))
    return out, total


def bench_lockstep(report: dict, episodes: int = 20, spec_path: Path = DEMO, min_steps: int = 0,
                   stages: bool = False, cpu_clock: bool = True) -> None:
    """per_step and mission sections, from `episodes` lockstep episodes (seeds 0, 1, ...), more when
    fewer than `min_steps` steps without a trigger were seen by then; `stages`: the stage split
    (StageProbe) too, the slowest 1 % printed on stderr."""
    import zenoh  # noqa: F401  (the feed needs it; fail here, not mid-run)

    from companion.feed import Feed
    from etgoa_msgs.zenoh_config import make_config
    from etgoa.experiments.mavlink_episode import run_episode_mavlink
    from mission_specs.model.policies import spec_policies
    from mission_specs import load_spec
    from etgoa_msgs.ports import free_tcp_endpoint

    from companion.warmup import warm
    from mission_specs.model.agent_view import AgentView
    from mission_specs.model.chart import a_priori_map

    spec = load_spec(spec_path)
    policies = spec_policies(spec)
    # as `etgoa companion` does before its first frame: without it the first episode's step 1 loaded the
    # watch kernels (16-20 ms, the one plain step over 10 ms of every run: a compile the product never has)
    warm(AgentView.of(spec), policies, a_priori_map(spec, 0))
    endpoint = free_tcp_endpoint()
    feed = Feed(make_config("peer", listen=[endpoint]), "bench")
    gcs = _gcs_process(endpoint)
    plain, plain_with_send, plain_cpu, triggered, changed, compute = [], [], [], [], [], []
    plain_from_arrival, plain_cpu_to_ack = [], []
    base_plain, base_triggered = [], []
    retarget, initial = [], []
    outcomes = []
    probe = StageProbe(cpu_clock) if stages else None
    if probe is not None:
        probe.install()
    try:
        time.sleep(1.0)  # let the gcs connect and subscribe
        seed = -1
        while seed + 1 < episodes or len(plain) < min_steps:
            seed += 1
            agents: list = []
            timer = StepTimer(probe, cpu_clock)
            summary = run_episode_mavlink(spec, policies, "etgoa", seed, feed=feed, keep_agent=agents, hooks=timer)
            agent = agents[0]
            outcomes.append(summary["delivered"])
            for (step, dt, before_ack, cpu, assessed, goal_changed), from_arrival, cpu_ack in zip(
                    timer.step_log, timer.from_arrival, timer.cpu_to_ack):
                if goal_changed:
                    changed.append(dt)
                elif assessed:
                    triggered.append(dt)
                else:
                    plain.append(before_ack)
                    plain_with_send.append(dt)
                    plain_cpu.append(cpu)
                    plain_cpu_to_ack.append(cpu_ack)
                    plain_from_arrival.append(from_arrival)
            for step, dt in timer.mission_latency:
                (initial if step == 0 else retarget).append(dt)
            compute += [rec.compute_ms / 1e3 for rec in agent.core.history]
            steps, _ = in_process_updates(spec, policies, "etgoa", seed)
            for dt, assessed in steps:
                (base_triggered if assessed else base_plain).append(dt)
    finally:
        if probe is not None:
            probe.uninstall()
        _stop(gcs)
        feed.close()
    step = latency_summary(plain)
    base = latency_summary(base_plain)
    arrival = latency_summary(plain_from_arrival)
    report["companion"] = {
        "spec": spec_path.name, "episodes": seed + 1, "rollouts": spec.assessment.rollouts,
        "delivered": sum(outcomes),
        "per_step_no_trigger": step,
        "per_step_no_trigger_cpu": latency_summary(plain_cpu),
        "per_step_no_trigger_cpu_to_ack": latency_summary(plain_cpu_to_ack),
        "per_step_no_trigger_from_arrival": arrival,
        "per_step_no_trigger_over_10ms": int(sum(1 for v in plain_from_arrival if v * 1e3 > ISSUE19_STEP_MAX_MS)),
        "issue19_target": f"p99 <= {ISSUE19_STEP_P99_MS} ms and no step over {ISSUE19_STEP_MAX_MS} ms "
                          "(datagram read to ack, steps without a trigger)",
        "issue19_p99_ok": arrival["p99_ms"] is not None and arrival["p99_ms"] <= ISSUE19_STEP_P99_MS,
        "issue19_max_ok": arrival["max_ms"] is not None and arrival["max_ms"] <= ISSUE19_STEP_MAX_MS,
        "per_step_no_trigger_with_ack_sendto": latency_summary(plain_with_send),
        "per_step_no_trigger_baseline_core_update": base,
        "per_step_mavlink_and_feed_overhead_p50_ms": (step["p50_ms"] or 0) - (base["p50_ms"] or 0),
        "per_step_with_assessment": latency_summary(triggered),
        "per_step_with_goal_change": latency_summary(changed),
        "per_step_target": f"p99 < {TARGET_STEP_P99_MS} ms without a trigger",
        "per_step_ok": step["p99_ms"] is not None and step["p99_ms"] < TARGET_STEP_P99_MS,
        "mission_latency_retarget": latency_summary(retarget),
        "mission_latency_initial": latency_summary(initial),
        "mission_latency_baseline_assessment_only": latency_summary(compute),
        "mission_target": f"p95 < {TARGET_MISSION_P95_MS} ms (frame arrival -> new mission confirmed)",
        "mission_ok": bool(retarget) and _pct(np.asarray(retarget) * 1e3, 95) < TARGET_MISSION_P95_MS,
    }
    if probe is not None:
        report["companion"]["stages"] = probe.report()


def _frames(sock, mav, until: float, on_frame) -> None:
    parser = mav.MAVLink(None, 255, 190)
    parser.robust_parsing = True
    while time.monotonic() < until:
        r, _, _ = select.select([sock], [], [], 0.1)
        if not r:
            continue
        data = sock.recv(65535)
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "ETGOA_SENSOR" and on_frame(m):
                return


def bench_cpu(report: dict, seed: int = 8, speedup: float = 10.0, spec_path: Path = DEMO) -> None:
    """The companion's CPU share at `speedup` steps per second (a real-time SITL)."""
    from etgoa_msgs.mavlink import etgoa as mav
    from mission_specs.model.policies import spec_policies
    from mission_specs import load_spec
    from etgoa_msgs.ports import free_tcp_endpoint

    spec = load_spec(spec_path)
    policies = spec_policies(spec)
    onboard = _free_port()
    gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_sock.bind(("127.0.0.1", 0))
    endpoint = free_tcp_endpoint()
    py = [sys.executable, "-m", "etgoa.cli"]
    env = dict(os.environ, MAVLINK20="1")
    procs = {}
    marks, memory = {}, {}
    try:
        procs["companion"] = subprocess.Popen(
            py + ["companion", str(spec_path), "--connect", f"udpin:127.0.0.1:{onboard}", "--seed", str(seed),
                  "--vehicle-id", "bench", "--zenoh-mode", "peer", "--zenoh-listen", endpoint, "--quiet"],
            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs["gcs"] = _gcs_process(endpoint)
        procs["sitl"] = subprocess.Popen(
            py + ["sitl", str(spec_path), "--companion", f"udpout:127.0.0.1:{onboard}", "--gcs",
                  f"udpout:127.0.0.1:{gcs_sock.getsockname()[1]}", "--seed", str(seed), "--speedup", str(speedup),
                  "--quiet"], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

        def mark(name, m):
            marks[name] = (time.monotonic(), m.step, _cpu_seconds(procs["companion"].pid),
                           _cpu_seconds(procs["sitl"].pid))
            memory[name] = memory_kib(procs["companion"].pid)

        def on_frame(m):
            armed = m.flags & mav.ETGOA_SENSOR_FLAGS_ARMED
            if armed and "start" not in marks:
                mark("start", m)
            if "start" in marks and m.flags & (mav.ETGOA_SENSOR_FLAGS_REACHED | mav.ETGOA_SENSOR_FLAGS_EPISODE_OVER):
                mark("end", m)
                return True
            return False
        _frames(gcs_sock, mav, time.monotonic() + 60 + spec.episode.steps / speedup, on_frame)
    finally:
        for name in ("sitl", "companion", "gcs"):
            _stop(procs.get(name))
        gcs_sock.close()
    if "end" not in marks:
        report["companion_cpu"] = {"error": "the real-time episode did not end", "marks": list(marks)}
        return
    (t0, s0, c0, v0), (t1, s1, c1, v1) = marks["start"], marks["end"]
    wall = t1 - t0
    _, core_s = in_process_updates(spec, policies, "etgoa", seed)
    report["companion_cpu"] = {
        "spec": spec_path.name, "seed": seed, "steps_per_s_set": speedup * 1.0,
        "steps": s1 - s0, "wall_s": wall, "steps_per_s_seen": (s1 - s0) / wall if wall > 0 else None,
        "companion_cpu_share": (c1 - c0) / wall, "companion_cpu_ms_per_step": 1e3 * (c1 - c0) / max(1, s1 - s0),
        "baseline_sitl_cpu_share": (v1 - v0) / wall,
        "baseline_in_process_core_share": core_s / wall,
        "companion_resident_mib": {f"{name}_{key}": round(kib / 1024, 1) for name in ("start", "end")
                                   for key, kib in memory.get(name, {}).items()},
        "note": "share of one CPU (1.0 = one core busy); /proc ticks are 10 ms, so short runs are coarse",
    }


def run(report: dict, episodes: int = 20) -> None:
    """scripts/bench's hook: adds report["companion"] and report["companion_cpu"]."""
    bench_lockstep(report, episodes)
    bench_cpu(report)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.agent_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--steps", type=int, default=0,
                    help="run more episodes until this many steps without a trigger were timed (issue 19: 10000)")
    ap.add_argument("--skip-cpu", action="store_true")
    ap.add_argument("--no-cpu-clock", action="store_true",
                    help="read no CPU clock inside the timed window (no CPU figures): each read is a system call")
    ap.add_argument("--core-wall-clock", action="store_true",
                    help="experiment: the core's CPU-time reads read the wall clock (wall_clock_in_core)")
    ap.add_argument("--stages", action="store_true",
                    help="time each step's stages (read, decode, routing, core, work, ack); the slowest 1 %% on stderr")
    args = ap.parse_args(argv)
    report: dict = {}
    if args.core_wall_clock:
        wall_clock_in_core()
    bench_lockstep(report, args.episodes, min_steps=args.steps, stages=args.stages, cpu_clock=not args.no_cpu_clock)
    report["companion"]["clocks"] = {"cpu_clock_in_window": not args.no_cpu_clock,
                                     "core_wall_clock_experiment": args.core_wall_clock}
    if not args.skip_cpu:
        bench_cpu(report)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
