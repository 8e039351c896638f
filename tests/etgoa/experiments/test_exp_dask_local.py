"""`--scheduler local`: the Dask cluster we start ourselves runs its workers as docs/scale.md says
(no MALLOC_TRIM_THRESHOLD_, no profiler, slow housekeeping) and gives the pool's records."""
from __future__ import annotations

import os

import pytest

from etgoa.experiments.executors import QUIET_CLUSTER, TRIM_VARIABLE, DaskCluster, LocalPool
from etgoa.experiments.inprocess_episode import TIMING_KEYS
from etgoa.experiments.runner import episode_seeds, tasks_for
from mission_specs import load_spec
from tests.support import ROOT

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _untimed(value):
    """A record without its timing fields, at any depth (an assessment's own compute_ms included)."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k not in TIMING_KEYS and k != "cpu_ms"}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _worker_settings():
    import dask

    return os.environ.get(TRIM_VARIABLE), {k: dask.config.get(k) for k in QUIET_CLUSTER}


def test_local_cluster_workers_are_quiet_and_agree_with_the_pool():
    specs = [load_spec(ROOT / "mission_specs" / "experiment1_dynamic.toml")]
    jobs = list(enumerate(tasks_for([(0, "etgoa"), (0, "random")], episode_seeds(3, 3))))
    with LocalPool(specs, "inprocess", 2) as pool:
        want = dict(pool.map_unordered(jobs))
    with DaskCluster(specs, "inprocess", "local", 2) as cluster:
        settings = cluster.client.run(_worker_settings)
        got = dict(cluster.map_unordered(jobs))
    assert len(settings) == 2
    for trim, config in settings.values():
        assert trim is None and config == QUIET_CLUSTER
    assert _untimed(got) == _untimed(want) and len(got) == len(jobs)
