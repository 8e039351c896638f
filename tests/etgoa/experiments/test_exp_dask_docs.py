"""docs/scale.md's Dask configuration, cut from the page and used as written: a real scheduler and a
real nanny worker (`dask worker`, as the page says to start them) read it from DASK_CONFIG, and the
worker process runs without MALLOC_TRIM_THRESHOLD_ and with the housekeeping `--scheduler local` uses."""
from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from etgoa.experiments.executors import QUIET_CLUSTER, TRIM_VARIABLE
from etgoa_msgs.ports import free_port
from tests.support import ROOT

pytestmark = [pytest.mark.integration, pytest.mark.slow]
DASK = str(Path(sys.executable).parent / "dask")


def _docs_config() -> str:
    page = (ROOT / "docs" / "scale.md").read_text()
    block = re.search(r"<!-- etgoa-dask-config -->\s*```yaml\n(.*?)```\s*<!-- /etgoa-dask-config -->", page, re.S)
    assert block, "docs/scale.md lost its marked Dask configuration block"
    # the block is indented as part of a numbered list item
    return "\n".join(line[3:] if line.startswith("   ") else line for line in block.group(1).splitlines()) + "\n"


def _flatten(table: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in table.items():
        if isinstance(v, dict) and k != "pre-spawn-environ":
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_the_pages_config_is_what_the_local_cluster_sets():
    import yaml

    flat = _flatten(yaml.safe_load(_docs_config()))
    assert flat.pop("distributed.nanny.pre-spawn-environ") == {TRIM_VARIABLE: None}
    assert flat == QUIET_CLUSTER


def _worker_state():
    import dask

    return os.environ.get(TRIM_VARIABLE), {k: dask.config.get(k) for k in QUIET_CLUSTER}


def test_a_nanny_worker_started_as_the_page_says_gets_all_of_it(tmp_path):
    from distributed import Client

    (tmp_path / "etgoa.yaml").write_text(_docs_config())
    env = {**os.environ, "PYTHONPATH": str(ROOT), "DASK_CONFIG": str(tmp_path)}
    env.pop(TRIM_VARIABLE, None)
    port = free_port(socket.SOCK_STREAM)
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)]
    procs.append(subprocess.Popen([DASK, "worker", address, "--nworkers", "1", "--nthreads", "1", "--host",
                                   "127.0.0.1", "--no-dashboard"], env=env, cwd=tmp_path,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
    try:
        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
            (trim, config), = client.run(_worker_state).values()
            scheduler_tick = client.run_on_scheduler(lambda: __import__("dask").config.get("distributed.admin.tick.interval"))
        assert trim is None and config == QUIET_CLUSTER
        assert scheduler_tick == QUIET_CLUSTER["distributed.admin.tick.interval"]
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            p.wait(20)
