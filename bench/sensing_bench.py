"""Per-step cost of the sensing layer (companion/sensing), each figure beside a same-run baseline.

  per_step        companion processing per step without a trigger (frame complete -> ack handed to the
                  socket, as bench/agent_bench.py's per_step), over the same lockstep episodes of
                  demo.toml with a real SITL process, once per source: `etgoa` (the dialect frame, the
                  baseline) and `virtual` (the a-priori map of the seed sensed at the estimate).
  read            one `Sensing.read` alone, in-process: virtual on the demo map, and the perception
                  source's payload parse for a 40-hazard message; baseline: the dialect source.
  own_step        one own step made from a GLOBAL_POSITION_INT (companion/live/own_steps.py), with the
                  virtual read inside it.
  many_detections `core.update` per step when every frame carries MAX_DETECTIONS (256, the most a frame
                  may carry: companion/live/plausibility.py) hazards in view, as a cluttered scene or a
                  forger on an unsigned link would send; baseline: the same in-process episodes with the
                  world's own detections. Steps with and without an assessment apart (256 hazards no
                  map had are a surprise: most steps re-assess).
  obstacle        `--sensing obstacle`: the SITL's ATTITUDE + OBSTACLE_DISTANCE of the demo map at a
                  random cell handed in (decoded beforehand), then the read that folds the sweep into
                  the crater map.

    python -m bench.sensing_bench [--episodes N]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from bench.agent_bench import TARGET_STEP_P99_MS, StepTimer, latency_summary  # noqa: E402
from etgoa_msgs.ports import free_port  # noqa: E402
from etgoa.processes import stop  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "mission_specs" / "demo.toml"


def _episode(spec, policies, seed: int, sensing) -> StepTimer:
    from companion.live import Companion, CompanionSettings
    from companion.vehicle_link import VehicleLink
    from etgoa.experiments.mavlink_episode import sitl_command

    port = free_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    timer = StepTimer()
    agent = Companion(CompanionSettings.of(spec, "bench", seed=seed, policies=policies), link,
                      sensing=sensing, hooks=timer)
    proc = subprocess.Popen(sitl_command(spec.path, port, free_port(), 1, seed), env=dict(os.environ, MAVLINK20="1"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        agent.run(timeout_s=30, linger_s=0.1, stop=lambda: proc.poll() is not None or time.monotonic() > deadline)
    finally:
        stop(proc)
        agent.close()
        link.close()
    return timer


def _loop_ns(fn, n: int) -> dict:
    t = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn(i)
        t[i] = time.perf_counter_ns() - t0
    return {"n": n, "p50_us": float(np.percentile(t, 50)) / 1e3, "p99_us": float(np.percentile(t, 99)) / 1e3}


def bench_reads(report: dict, n: int = 20000) -> None:
    from companion.live.frames import Frame
    from companion.live.own_steps import OwnSteps
    from companion.sensing.dialect import DialectSensing
    from companion.sensing.perception import parse
    from companion.sensing.virtual import VirtualSensing
    from etgoa_msgs.mavlink import etgoa as mav
    from mission_specs.model.agent_view import AgentView
    from mission_specs.model.chart import a_priori_map
    from mission_specs.model.geo import GridFrame
    from mission_specs.model.kernel import detections
    from mission_specs import load_spec

    view = AgentView.of(load_spec(DEMO))
    hz = a_priori_map(load_spec(DEMO), 8)
    virtual = VirtualSensing(hz, view.vehicle.fov_radius)
    cells = np.random.default_rng(1).integers(0, 50, size=(n, 2))
    sensor = mav.MAVLink_etgoa_sensor_message(0, 3, 10.0, 10.0, 2, 1, 0, 3, 0, 0)
    fr = Frame(sensor=sensor, detections={0: list(detections(hz, 10, 10, 10.0))[:3]})
    dialect = DialectSensing()
    payload = json.dumps({"schema": "etgoa.detections/1", "hazards": [
        {"kind": "crater", "x": float(x), "y": float(y), "r": float(r)} for x, y, r, _ in hz[:40]]}).encode()
    grid = GridFrame.from_spec(view)
    own = OwnSteps(view, grid, virtual, 1.0, time.monotonic)
    msgs = [mav.MAVLink_global_position_int_message(i, *grid.cell_to_e7(i % 50, (i // 50) % 50), 0, 0, 0, 0, 0, 0)
            for i in range(n)]
    from companion.sensing.obstacle import ObstacleSensing
    from mission_specs.model.chart import a_priori_map
    from sitl_sim.sensing import sweep_messages

    spec = load_spec(DEMO)
    tx, rx = mav.MAVLink(None, 1, 1), mav.MAVLink(None)
    k = n // 10
    sweeps = [[rx.decode(bytearray(m.pack(tx))) for m in sweep_messages(spec, hz, *cells[i], 90.0 * (i % 4), i)]
              for i in range(k)]
    obstacle = ObstacleSensing(view, a_priori_map(spec, 8))

    def obstacle_read(i):
        for m in sweeps[i]:
            obstacle.on_message(m)
        obstacle.read(i, *cells[i])

    report["sensing_read"] = {
        "virtual": _loop_ns(lambda i: virtual.read(i, *cells[i]), n),
        "obstacle_sweep_and_read": _loop_ns(obstacle_read, k),
        "perception_parse_40_hazards": _loop_ns(lambda i: parse(payload, 50, 50), n // 4),
        "baseline_dialect": _loop_ns(lambda i: dialect.read(i, 10, 10, fr), n),
        "own_step_with_virtual_read": _loop_ns(lambda i: own.on_position(msgs[i], None, True, 1), n),
    }


def bench_steps(report: dict, episodes: int) -> None:
    from companion.sensing.virtual import VirtualSensing
    from mission_specs.model.agent_view import AgentView
    from mission_specs.model.chart import a_priori_map
    from mission_specs.model.policies import spec_policies
    from mission_specs import load_spec

    spec = load_spec(DEMO)
    policies = spec_policies(spec)
    view = AgentView.of(spec)
    plain = {"etgoa": [], "virtual": []}
    for seed in range(episodes):
        for name in ("etgoa", "virtual"):
            sensing = VirtualSensing(a_priori_map(spec, seed), view.vehicle.fov_radius) if name == "virtual" else None
            timer = _episode(spec, policies, seed, sensing)
            plain[name] += [before_ack for _, _, before_ack, _, assessed, changed in timer.step_log
                            if not assessed and not changed]
    v, base = latency_summary(plain["virtual"]), latency_summary(plain["etgoa"])
    report["sensing_per_step"] = {
        "spec": DEMO.name, "episodes": episodes, "per_step_no_trigger_virtual": v,
        "per_step_no_trigger_baseline_etgoa": base,
        "virtual_overhead_p50_ms": (v["p50_ms"] or 0) - (base["p50_ms"] or 0),
        "target": f"p99 < {TARGET_STEP_P99_MS} ms without a trigger",
        "ok": v["p99_ms"] is not None and v["p99_ms"] < TARGET_STEP_P99_MS,
    }


def _cluttered(obs, rng, n: int):
    """`obs` with n hazards in its field of view, counts to match (what the intake would let through)."""
    import dataclasses

    from mission_specs import Hazard

    ang, dist = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 4.0, n)
    kinds = rng.random(n) < 0.5
    dets = tuple(Hazard("crater" if k else "dust", float(obs.x + d * np.cos(a)), float(obs.y + d * np.sin(a)), 1.0)
                 for k, a, d in zip(kinds, ang, dist))
    return dataclasses.replace(obs, detections=dets, craters=int(kinds.sum()), dust=int(n - kinds.sum()))


def bench_many_detections(report: dict, episodes: int = 5) -> None:
    from companion.core import new_core
    from companion.live.plausibility import MAX_DETECTIONS
    from mission_specs.model.policies import spec_policies
    from mission_specs import load_spec
    from sitl_sim.world import DeliveryWorld

    spec = load_spec(DEMO)
    policies = spec_policies(spec)
    times = {"world": ([], []), "cluttered": ([], [])}  # (plain steps, assessed steps) in seconds
    for seed in range(episodes):
        for case, (plain, assessed) in times.items():
            rng = np.random.default_rng(seed)
            world = DeliveryWorld(spec, policies)
            obs = world.reset(seed)
            core = new_core(spec, policies, "etgoa", seed)
            dec = core.reset(obs, world.initial_hazards)
            for _ in range(spec.episode.steps):
                obs = world.step(dec.goal)
                if obs.reached or obs.broken:
                    break
                if case == "cluttered":
                    obs = _cluttered(obs, rng, MAX_DETECTIONS)
                t0 = time.perf_counter()
                dec = core.update(obs)
                (assessed if dec.assessment is not None else plain).append(time.perf_counter() - t0)
    report["many_detections"] = {
        "spec": DEMO.name, "episodes": episodes, "detections_per_step": MAX_DETECTIONS,
        "per_step_no_assessment": latency_summary(times["cluttered"][0]),
        "per_step_with_assessment": latency_summary(times["cluttered"][1]),
        "baseline_world_no_assessment": latency_summary(times["world"][0]),
        "baseline_world_with_assessment": latency_summary(times["world"][1]),
    }


def run(report: dict, episodes: int = 10) -> None:
    bench_reads(report)
    bench_many_detections(report)
    bench_steps(report, episodes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.sensing_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    report: dict = {}
    run(report, args.episodes)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
