"""Run many episodes on paired seeds, in parallel, through a pluggable transport.

Paired design: episode i of a run with --seed S uses the episode seed `episode_seed(S, i)`
for every strategy (and every spec), and the world draws its map, events and motion noise
from that seed alone, so the strategies meet identical world instances.

A transport is a function (spec, strategy, episode seed) -> episode record (see
`inprocess` for the record's keys), named in TRANSPORTS as "module:function" and imported
only when used, so a MAVLink transport plugs in with one line and its own module.
"""
from __future__ import annotations

import importlib
import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from etgoa.experiments.progress import Progress
from mission_specs import MissionSpec

TRANSPORTS = {
    "inprocess": "etgoa.experiments.inprocess_transport:run",
    "mavlink": "etgoa.experiments.mavlink_transport:run",  # a SITL process in lockstep + the companion
    "in_mission": "etgoa.experiments.in_mission:run",  # the calibration experiment's episodes (strategy "at=...")
}

SEED_STRIDE = 1_000_003  # a prime larger than any episode count: seeds of different runs never meet


def episode_seed(seed: int, i: int) -> int:
    return int(seed) * SEED_STRIDE + int(i)


def episode_seeds(seed: int, n: int) -> list[int]:
    return [episode_seed(seed, i) for i in range(n)]


def transport(name: str) -> Callable[[MissionSpec, str, int], dict]:
    if name not in TRANSPORTS:
        raise ValueError(f"unknown transport {name!r}; choose from {', '.join(TRANSPORTS)}")
    module, func = TRANSPORTS[name].split(":")
    return getattr(importlib.import_module(module), func)


@dataclass(frozen=True)
class Task:
    spec: int  # index into the specs list
    strategy: str
    episode: int  # index within the run
    seed: int  # episode seed


def tasks_for(groups: Sequence[tuple[int, str]], seeds: Sequence[int]) -> list[Task]:
    """One task per (spec index, strategy) group and seed; episode i gets seeds[i] in every group."""
    return [Task(s, strat, i, seed) for s, strat in groups for i, seed in enumerate(seeds)]


# -- workers: the specs and the transport are sent once per worker, tasks are tiny
_SPECS: Sequence[MissionSpec] = ()
_RUN: Callable | None = None


def _init_worker(specs: Sequence[MissionSpec], transport_name: str, threads: int | None = None) -> None:
    global _SPECS, _RUN
    _SPECS, _RUN = specs, transport(transport_name)
    from companion import map_kernel, rollout_kernel

    if threads is not None:  # the pool already fills the cores: one rollout thread per worker
        rollout_kernel.use_threads(threads)
    if rollout_kernel.compiled_path():  # load the kernels now, not inside the first episode's compute time
        rollout_kernel.warm()
        map_kernel.warm()


def _run_task(job: tuple[int, Task]) -> tuple[int, dict]:
    k, task = job
    t0 = time.perf_counter()
    rec = _RUN(_SPECS[task.spec], task.strategy, task.seed)
    rec["wall_ms"] = round((time.perf_counter() - t0) * 1e3, 3)
    return k, rec


class EpisodeRunner:
    """Runs batches of tasks on one pool; records come back in task order whatever `jobs` is.

    jobs <= 1 runs in this process. Otherwise a pool of `jobs` spawned workers (spawn, not
    fork: a later transport may hold sockets or runtimes that do not survive a fork).
    """

    def __init__(self, specs: Sequence[MissionSpec], transport_name: str = "inprocess", jobs: int = 1,
                 progress: bool = True):
        transport(transport_name)  # fail early on an unknown name
        self.specs, self.transport_name, self.jobs, self.progress = list(specs), transport_name, jobs, progress
        self.pool = None

    def __enter__(self) -> "EpisodeRunner":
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

    def run(self, tasks: Sequence[Task], label: str = "episodes") -> list[dict]:
        results: list[dict | None] = [None] * len(tasks)
        jobs_in = list(enumerate(tasks))
        with Progress(len(tasks), label, enabled=self.progress) as bar:
            it = (self.pool.imap_unordered(_run_task, jobs_in, chunksize=1) if self.pool is not None
                  else map(_run_task, jobs_in))
            for k, rec in it:
                results[k] = rec
                bar.update()
        return results  # type: ignore[return-value]


def run_tasks(specs: Sequence[MissionSpec], tasks: Sequence[Task], transport_name: str = "inprocess",
              jobs: int = 1, label: str = "episodes", progress: bool = True) -> list[dict]:
    """One batch on a pool of its own."""
    with EpisodeRunner(specs, transport_name, jobs, progress) as runner:
        return runner.run(tasks, label)
