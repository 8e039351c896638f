"""Sweeps on Dask distributed: a real scheduler and two real worker processes on loopback, started
with Dask's own command line, give the same records as the local pool, and survive a worker's death."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from etgoa_msgs.ports import free_port
from tests.support import ROOT

pytestmark = [pytest.mark.integration, pytest.mark.slow]

DASK = str(Path(sys.executable).parent / "dask")
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MAVLINK20": "1"}
SWEEP = ["experiment", "difficulty", "--seed", "11", "--episodes", "12", "--jobs", "2"]


def _wait_port(port: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, "the scheduler exited"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port}")


@pytest.fixture
def cluster(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    procs = []

    def start(*args, log):
        p = subprocess.Popen([DASK, *args], cwd=tmp_path, env=ENV, stdout=open(tmp_path / log, "w"),
                             stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(p)
        return p

    scheduler = start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard", log="scheduler.log")
    _wait_port(port, scheduler)
    address = f"tcp://127.0.0.1:{port}"
    # no nanny: each worker is one process, so killing it is a worker's death, not a restart
    workers = [start("worker", address, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1", "--no-dashboard",
                     "--name", f"w{i}", log=f"worker{i}.log") for i in range(2)]
    _wait_for_workers(address, 2)
    yield address, workers
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def _wait_for_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout=30) as c:
        c.wait_for_workers(n, timeout=60)


def _etgoa(*args, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "etgoa.cli", *args, "--out", str(out)], cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _same_records(a: Path, b: Path) -> None:
    """episodes.csv and results.json equal, timings aside (the compute and wall columns, the timing block)."""
    def rows(d):
        lines = (d / "episodes.csv").read_text().splitlines()
        head = lines[0].split(",")
        keep = [i for i, c in enumerate(head) if c not in ("compute_ms", "wall_ms")]
        return [[r.split(",")[i] for i in keep] for r in lines]

    def results(d):
        def strip(o):
            if isinstance(o, dict):
                return {k: strip(v) for k, v in o.items() if k != "timing" and not k.endswith("_ms")
                        and not k.endswith("_ms_mean") and "ms_per" not in k}
            return [strip(v) for v in o] if isinstance(o, list) else o
        return strip(json.loads((d / "results.json").read_text()))

    assert rows(a) == rows(b)
    assert results(a) == results(b)


def test_a_sweep_on_a_dask_cluster_gives_the_local_pools_records_and_survives_a_dead_worker(cluster, tmp_path):
    address, workers = cluster
    local = _etgoa(*SWEEP, out=tmp_path / "local")
    assert local.wait(300) == 0, local.stderr.read()
    on_dask = _etgoa(*SWEEP, "--scheduler", address, out=tmp_path / "dask")
    assert on_dask.wait(300) == 0, on_dask.stderr.read()
    _same_records(tmp_path / "local", tmp_path / "dask")
    assert "Dask cluster at " + address in (tmp_path / "dask" / "results.json").read_text()

    # the same sweep again; once a third of it is done, one worker dies (SIGKILL, no goodbye)
    sweep = _etgoa(*SWEEP, "--scheduler", address, out=tmp_path / "dask_killed")
    killed_mid_sweep = False
    for line in sweep.stderr:  # a progress line per 10 % when stderr is not a terminal
        done, total = (int(v) for v in line.split("] ")[1].split()[0].split("/")) if "] " in line else (0, 1)
        if done * 3 >= total:
            assert workers[0].poll() is None and sweep.poll() is None
            os.killpg(workers[0].pid, signal.SIGKILL)
            killed_mid_sweep = done < total
            break
    rest = sweep.stderr.read()
    assert sweep.wait(300) == 0, rest
    assert killed_mid_sweep
    assert workers[0].wait(10) == -signal.SIGKILL and workers[1].poll() is None
    _same_records(tmp_path / "local", tmp_path / "dask_killed")


def test_a_scheduler_that_is_not_an_address_is_refused_with_one_line(tmp_path):
    p = _etgoa(*SWEEP, "--scheduler", "http://example.org/x", out=tmp_path / "x")
    assert p.wait(60) == 2
    err = p.stderr.read()
    assert "--scheduler" in err and "tcp://HOST:PORT" in err and "Traceback" not in err
