"""SITL throughput: grid steps per second at maximum speedup in lockstep, over real UDP.

`run(report)` (called by scripts/bench) starts `python -m sitl_sim SPEC --lockstep --speedup 0`
and plays a companion-like pymavlink client that, like the real companion, parses every
message, waits for each step's ETGOA_SENSOR and all its ETGOA_DETECTIONS, and answers
ETGOA_STEP_ACK. It measures once with that link alone and once with a second (GCS) link
attached that receives the same telemetry. The rover is sent to the goal
with the most hazards around it and kept unbreakable, so most steps carry dozens of
detections: a pessimistic figure.
"""
from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from etgoa.processes import stop as stop_process

os.environ.setdefault("MAVLINK20", "1")

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "mission_specs" / "demo.toml"



class _Companion:
    """Just enough of a companion: a socket, the dialect parser, request/answer helpers."""

    def __init__(self):
        from etgoa_msgs.mavlink import etgoa

        self.mav_mod = etgoa
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = etgoa.MAVLink(None, 1, 191)
        self.peer = None
        self.queue: list = []

    def recv(self, timeout: float) -> list:
        r, _, _ = select.select([self.sock], [], [], timeout)
        out = []
        while r:
            try:
                data, self.peer = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            out += self.mav.parse_buffer(data) or []
        return out

    def wait(self, mtype: str, cond=lambda m: True, timeout: float = 10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for m in self.recv(0.05):
                if m.get_type() == mtype and cond(m):
                    return m
        raise TimeoutError(f"no {mtype} from the SITL")

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256


def _drain(port_box: list, stop: threading.Event) -> None:
    """A passive second link (a GCS): receive and drop everything."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port_box.append(s.getsockname()[1])
    s.settimeout(0.1)
    while not stop.is_set():
        try:
            s.recv(65535)
        except (socket.timeout, OSError):
            pass
    s.close()


def measure(links: int, seconds: float = 3.0, spec: Path = SPEC) -> dict:
    """Steps/s in lockstep at speedup 0 with the companion link (+ a GCS link if links == 2)."""
    comp = _Companion()
    m = comp.mav_mod
    stop = threading.Event()
    gcs_arg = "none"
    drain = None
    if links == 2:
        box: list = []
        drain = threading.Thread(target=_drain, args=(box, stop), daemon=True)
        drain.start()
        while not box:
            time.sleep(0.01)
        gcs_arg = f"udpout:127.0.0.1:{box[0]}"
    env = dict(os.environ, MAVLINK20="1")
    proc = subprocess.Popen([sys.executable, "-m", "sitl_sim", str(spec), "--lockstep", "--speedup", "0", "--quiet",
                             "--gcs", gcs_arg, "--companion", f"udpout:127.0.0.1:{comp.port}"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        comp.wait("HEARTBEAT", timeout=30)
        for name, value, ptype in (("SIM_BREAK_HITS", 1_000_000, m.MAV_PARAM_TYPE_INT32),
                                   ("SIM_EP_STEPS", 10_000_000, m.MAV_PARAM_TYPE_INT32)):
            comp.send(m.MAVLink_param_set_message(1, 1, name.encode(), value, ptype))
            comp.wait("PARAM_VALUE", lambda v, n=name: v.param_id == n)
        from mission_specs.model.geo import GridFrame
        from mission_specs import load_spec

        sp = load_spec(spec)
        g = sp.goals[_busiest_goal(sp)]
        lat, lon = GridFrame.from_spec(sp).cell_to_e7(g.x, g.y)
        comp.send(m.MAVLink_command_int_message(1, 1, m.MAV_FRAME_GLOBAL_INT, m.MAV_CMD_DO_REPOSITION, 0, 0,
                                                -1, m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0, lat, lon, 0))
        comp.wait("COMMAND_ACK", lambda a: a.command == m.MAV_CMD_DO_REPOSITION)
        comp.send(m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        comp.wait("COMMAND_ACK", lambda a: a.command == m.MAV_CMD_COMPONENT_ARM_DISARM)

        last, need, got, dets = -1, None, 0, 0
        t_start, s_start, t_end = None, None, None
        warmup_until = time.monotonic() + 0.5
        deadline = warmup_until + seconds
        total_dets = 0
        while True:
            now = time.monotonic()
            if t_start is None and now >= warmup_until:
                t_start, s_start, total_dets = now, last, 0
            if now >= deadline:
                t_end = now
                break
            for msg in comp.recv(0.5):
                t = msg.get_type()
                if t == "ETGOA_SENSOR" and msg.step > last and need is None:
                    need, got, step = msg.n_detections, 0, msg.step
                elif t == "ETGOA_DETECTIONS" and need is not None and msg.step == step:
                    got += msg.count
                else:
                    continue
                if need is not None and got >= need:
                    comp.send(m.MAVLink_etgoa_step_ack_message(1, 1, step))
                    last, dets, need = step, got, None
                    total_dets += dets
        steps = last - s_start
        elapsed = t_end - t_start
        return {"steps_per_s": steps / elapsed, "steps": steps, "seconds": elapsed,
                "detections_per_step": total_dets / max(steps, 1)}
    finally:
        stop_process(proc)
        stop.set()
        if drain:
            drain.join(2)
        comp.sock.close()


def _busiest_goal(sp, seed: int = 0) -> int:
    """The goal with the most hazards in view once every map event has fired (episode seed 0)."""
    from mission_specs.model.kernel import detections
    from mission_specs.model.policies import spec_policies
    from sitl_sim.world import DeliveryWorld

    w = DeliveryWorld(sp, spec_policies(sp))
    w.reset(seed)
    for e in sp.events:
        w.apply_events(e.step)
    fov = sp.vehicle.fov_radius
    return max(range(len(sp.goals)), key=lambda i: len(detections(w.hazards, sp.goals[i].x, sp.goals[i].y, fov)))


def world_only(spec: Path = SPEC, steps: int = 3000) -> float:
    """In-process DeliveryWorld steps/s (driving to goal 0): the scale of the MAVLink overhead."""
    import dataclasses

    from mission_specs.model.policies import spec_policies
    from mission_specs import load_spec
    from sitl_sim.world import DeliveryWorld

    sp = load_spec(spec)
    sp = dataclasses.replace(sp, vehicle=dataclasses.replace(sp.vehicle, breaking_hits=10 ** 9))
    w = DeliveryWorld(sp, spec_policies(sp))
    w.reset(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        w.step(0)
        w.reached = False
    return steps / (time.perf_counter() - t0)


def run(report: dict, seconds: float = 3.0) -> None:
    one = measure(1, seconds)
    two = measure(2, seconds)
    report["sitl"] = {
        "lockstep_steps_per_s_1_link": one["steps_per_s"],
        "lockstep_steps_per_s_2_links": two["steps_per_s"],
        "detections_per_step": one["detections_per_step"],
        "world_only_steps_per_s": world_only(),
        "target_steps_per_s": 500,
    }


if __name__ == "__main__":
    r: dict = {}
    run(r)
    for k, v in r["sitl"].items():
        print(f"{k:32s} {v:,.1f}")
