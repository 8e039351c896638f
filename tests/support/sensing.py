"""Helpers for the sensing tests: hazard map files, and the MAVSDK test vehicle as a process."""
from __future__ import annotations

import json
from pathlib import Path

from mission_specs.model.hazards import KIND_NAME
from tests.support import PYTHON


def map_file(path: Path, hazards) -> Path:
    """Write a `etgoa.hazard_map/1` JSON file of (x, y, r, kind) rows."""
    rows = [{"kind": KIND_NAME[int(k)], "x": float(x), "y": float(y), "r": float(r)} for x, y, r, k in hazards]
    path.write_text(json.dumps({"schema": "etgoa.hazard_map/1", "hazards": rows}, indent=1))
    return path


def wall(y: int, x0: int, x1: int, r: float = 1.5, every: int = 2) -> list[tuple[float, float, float, int]]:
    """A row of craters across the grid at row `y`, from x0 to x1: a hazard the a-priori map lacks."""
    return [(float(x), float(y), r, 0) for x in range(x0, x1 + 1, every)]


def start_vehicle(procs, spec, url: str, *args, name: str = "mavsdk"):
    """The MAVSDK-server vehicle (tests/support/mavsdk_vehicle.py) as its own process, under `procs`."""
    from tests.support.e2e import Proc

    p = Proc(name, [PYTHON, "-m", "tests.support.mavsdk_vehicle", str(spec), "--url", url, *map(str, args)],
             procs.tmp / f"{name}-{len(procs.started)}.out")
    procs.started.append(p)
    return p


def run_lockstep(spec, policies, strategy: str, seed: int, sensing=None, goal_by: str = "mission",
                 timeout_s: float = 90.0, sitl_args: tuple[str, ...] = (), keep: list | None = None,
                 rewrite=None) -> dict:
    """One lockstep episode through a real `etgoa sitl` process (with `sitl_args`) with the companion
    in this process, given a sensing source and goal mode; returns the companion's summary (as
    run_episode_mavlink) and `mode`, the vehicle's custom_mode last heard. `keep`, a list, receives
    the Companion. `rewrite(datagram) -> datagram`: the vehicle's datagrams pass a UdpProxy
    (tests/support/udp_proxy.py, no faults) that may change them on the way."""
    import os
    import subprocess
    import tempfile
    import time

    from companion.live import Companion, CompanionSettings
    from companion.vehicle_link import VehicleLink
    from etgoa.experiments.mavlink_episode import sitl_command
    from etgoa_msgs.ports import free_port

    port = free_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    settings = CompanionSettings.of(spec, "sysid1", seed=seed, strategy=strategy, policies=policies,
                                    goal_by=goal_by)
    agent = Companion(settings, link, sensing=sensing)
    if keep is not None:
        keep.append(agent)
    err = tempfile.TemporaryFile()
    proxy = None
    if rewrite is not None:
        from tests.support.udp_proxy import Faults, UdpProxy

        proxy = UdpProxy(port, Faults(), rewrite=rewrite)
    proc = subprocess.Popen(sitl_command(spec.path, proxy.port if proxy else port, free_port(), 1, seed, extra=sitl_args),
                            env=dict(os.environ, MAVLINK20="1"), stdout=subprocess.DEVNULL, stderr=err)
    deadline = time.monotonic() + timeout_s
    try:
        agent.run(timeout_s=30.0, linger_s=0.2, stop=lambda: proc.poll() is not None or time.monotonic() > deadline)
        if agent.outcome is None:
            err.seek(0)
            raise AssertionError(f"seed {seed}: no end (step {agent.last_step}); SITL: {err.read()[-800:]!r}")
        return dict(agent.summary(), mode=link.vehicle.custom_mode)  # the vehicle's mode at the end
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        agent.close()
        link.close()
        err.close()
        if proxy is not None:
            proxy.close()
