"""Where episodes run: this process, a local process pool, or a Dask distributed cluster.

An executor takes numbered jobs `(k, Task)` and yields `(k, record)` as they finish, in any order;
the runner puts records back in task order. Every episode is seeded by its task alone, so which
executor ran it, on how many workers and in what order cannot change a record (timings aside).

Dask is imported only when a scheduler is named, so a sweep on one machine needs no Dask install.
A worker that dies mid-sweep is the scheduler's business: it reschedules the dead worker's
episodes on the others (up to `distributed.scheduler.allowed-failures` deaths per episode), so the
sweep costs those episodes a second run, not the sweep.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import os
import time
import uuid
from typing import Callable, Iterable, Iterator, Sequence

from mission_specs import MissionSpec

LOCAL_CLUSTER = "local"
TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"
log = logging.getLogger(__name__)
# Dask's housekeeping, set for the clusters we start (docs/scale.md says how to set it on others). On
# two cores every cycle it takes is an episode's: the worker's statistical profiler samples every
# thread's stack each 10 ms, taking the GIL from the episode (1,600 episodes 8 % slower with it); the
# 20 ms event-loop tick, the 100 ms memory monitor and the 500 ms system monitor (psutil over /proc,
# disks included) cost the scheduler, the nannies and each worker's event loop 24 % of the episodes'
# own CPU (measured per thread over 120 episodes), 9 % at these settings. They feed only Dask's own
# dashboard and blocked-loop warnings; a memory limit is then enforced within 1 s instead of 0.1 s.
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.disk": False,
}
CHUNK_MAX = 32  # episodes per Dask task at most
DASK_MISSING = "--scheduler needs Dask distributed: pip install 'etgoa[sweeps]'"


def run_one(run: Callable, specs: Sequence[MissionSpec], job) -> tuple[int, dict]:
    k, task = job
    t0 = time.perf_counter()
    rec = run(specs[task.spec], task.strategy, task.seed)
    rec["wall_ms"] = round((time.perf_counter() - t0) * 1e3, 3)
    return k, rec


# -- the process pool: the specs and the transport are sent once per worker, jobs are tiny
_SPECS: Sequence[MissionSpec] = ()
_RUN: Callable | None = None


def warm_worker(threads: int | None) -> None:
    """Load the compiled kernels before the first episode, so no episode's compute time holds a compile.

    Every kernel an assessment calls, as companion.warmup does: left to a worker's first episode, the
    belief's and the experience buffer's cost it 7 s of CPU on a cold cache (the frontier's episode 0
    on 2026-12-23), which that episode's CPU then carries.
    threads=1 where the executor already fills the cores with one worker process each."""
    from companion import rollout_kernel
    from companion.warmup import warm_kernels

    if threads is not None:
        rollout_kernel.use_threads(threads)
    if rollout_kernel.compiled_path():
        warm_kernels()


def _init_worker(specs: Sequence[MissionSpec], transport_name: str, threads: int | None = None) -> None:
    from etgoa.experiments.runner import transport  # the runner owns the transport table

    global _SPECS, _RUN
    _SPECS, _RUN = specs, transport(transport_name)
    warm_worker(threads)


def _pool_job(job) -> tuple[int, dict]:
    return run_one(_RUN, _SPECS, job)


def _pool_jobs(jobs) -> list[tuple[int, dict]]:
    return [run_one(_RUN, _SPECS, job) for job in jobs]


def same_world(jobs: Iterable) -> list[list]:
    """The jobs in runs that share a world (spec and episode seed), in the order each world first appears.

    Every strategy of an experiment starts episode i from the same world (the paired design), and a
    process keeps the tables of the maps it met (MapTables' cache, the belief's): one worker running a
    world's strategies back to back builds them once. Handed out one job at a time, the two workers of a
    pool had each built nearly every map of a run (Experiment 1: about 6 ms a truth map)."""
    runs: dict[tuple, list] = {}
    for job in jobs:
        runs.setdefault((job[1].spec, job[1].seed), []).append(job)
    return list(runs.values())


class LocalPool:
    """`jobs` spawned worker processes, or this process for jobs <= 1 (spawn, not fork: a
    transport may hold sockets or runtimes that do not survive a fork)."""

    def __init__(self, specs: Sequence[MissionSpec], transport_name: str, jobs: int):
        self.specs, self.transport_name, self.jobs = specs, transport_name, jobs
        self.pool = None

    def describe(self) -> str:
        return f"local pool of {self.jobs}" if self.jobs > 1 else "this process"

    def __enter__(self) -> "LocalPool":
        if self.jobs > 1:
            self.pool = mp.get_context("spawn").Pool(self.jobs, initializer=_init_worker,
                                                      initargs=(self.specs, self.transport_name, 1))
        else:
            _init_worker(self.specs, self.transport_name)
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            self.pool.close() if exc[0] is None else self.pool.terminate()
            self.pool.join()
            self.pool = None

    def map_unordered(self, jobs: Iterable) -> Iterator[tuple[int, dict]]:
        if self.pool is None:
            return map(_pool_job, jobs)
        return (r for done in self.pool.imap_unordered(_pool_jobs, same_world(jobs), chunksize=1) for r in done)


_WARMED = False  # per Dask worker process: its first job loads the kernels outside the episode's timing


def _dask_job(specs: Sequence[MissionSpec], transport_name: str, job) -> tuple[int, dict]:
    from etgoa.experiments.runner import transport

    global _WARMED
    if not _WARMED:
        warm_worker(1)  # a worker is one thread of one process: one rollout thread each
        if TRIM_VARIABLE in os.environ:
            log.warning("this Dask worker runs with %s set (its nanny's default): episodes run up to 2x slower; "
                        "start workers as docs/scale.md says", TRIM_VARIABLE)
        _WARMED = True
    return run_one(transport(transport_name), specs, job)


def _dask_chunk(specs, transport_name: str, chunk) -> list[tuple[int, dict]]:
    return [_dask_job(specs, transport_name, job) for job in chunk]


class DaskCluster:
    """A Dask distributed client: to a running scheduler (`tcp://HOST:PORT`), or to a cluster of
    `jobs` single-threaded worker processes started here on loopback (`local`)."""

    def __init__(self, specs: Sequence[MissionSpec], transport_name: str, scheduler: str, jobs: int):
        self.specs, self.transport_name, self.scheduler, self.jobs = specs, transport_name, scheduler, jobs
        self.cluster = self.client = self.specs_ref = None

    def describe(self) -> str:
        if self.scheduler == LOCAL_CLUSTER:
            return f"local Dask cluster of {self.jobs}"
        n = len(self.client.scheduler_info().get("workers", {})) if self.client is not None else "?"
        return f"Dask cluster at {self.scheduler} ({n} workers at the start)"

    def __enter__(self) -> "DaskCluster":
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise SystemExit(f"etgoa experiment: {DASK_MISSING}") from None
        if self.scheduler == LOCAL_CLUSTER:
            import dask

            # Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_ set, which turns off glibc's
            # adaptive mmap threshold: every large numpy array is then mapped and unmapped afresh,
            # and an episode runs 1.5-2.5x slower (measured). Workers get the environment without it.
            environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
            environ.pop(TRIM_VARIABLE, None)
            dask.config.set({"distributed.nanny.pre-spawn-environ": environ, **QUIET_CLUSTER})
            # threads_per_worker=1: an episode is numpy-bound Python; processes, not threads, scale it
            self.cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                        host="127.0.0.1", dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.scheduler, timeout=30)
            except OSError as e:
                raise SystemExit(f"etgoa experiment: no Dask scheduler at {self.scheduler}: {e}") from None
        # the specs go to every worker once; each job then carries only its task
        self.specs_ref = self.client.scatter(list(self.specs), broadcast=True, hash=False)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def map_unordered(self, jobs: Iterable) -> Iterator[tuple[int, dict]]:
        from distributed import KilledWorker, as_completed

        run = uuid.uuid4().hex[:8]  # keys unique per batch: the scheduler must not reuse another run's results
        jobs = [job for world in same_world(jobs) for job in world]  # a chunk holds whole worlds where it can
        # episodes travel in chunks: the scheduler's, the client's and each worker's bookkeeping per task
        # costs CPU the episodes share on small machines (1,600 episodes: 49 s one per task, 43 s in chunks
        # of 8, 41 s of 32, the pool 34 s); eight chunks per worker or more keep the end of a sweep even
        # and a dead worker's retry small
        workers = max(1, len(self.client.scheduler_info().get("workers", {})) or self.jobs)
        size = max(1, min(CHUNK_MAX, len(jobs) // (8 * workers)))
        chunks = [jobs[i:i + size] for i in range(0, len(jobs), size)]
        futures = [self.client.submit(_dask_chunk, self.specs_ref, self.transport_name, chunk,
                                      key=f"etgoa-episodes-{run}-{chunk[0][0]}", pure=False) for chunk in chunks]
        try:
            for f in as_completed(futures):
                yield from f.result()
                f.release()
        except KilledWorker as e:  # the episode outlived more workers than the scheduler allows
            raise SystemExit(f"etgoa experiment: an episode was lost with its workers, sweep abandoned: {e}") from None


def executor_for(specs: Sequence[MissionSpec], transport_name: str, jobs: int, scheduler: str | None):
    if scheduler is None:
        return LocalPool(specs, transport_name, jobs)
    return DaskCluster(specs, transport_name, scheduler, jobs)
