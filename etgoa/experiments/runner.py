"""Run many episodes on paired seeds, in parallel (executors.py), through a pluggable transport.

Paired design: episode i of a run with --seed S uses the episode seed `episode_seed(S, i)`
for every strategy (and every spec), and the world draws its map, events and motion noise
from that seed alone, so the strategies meet identical world instances.

A transport is a function (spec, strategy, episode seed) -> episode record (see
`inprocess` for the record's keys), named in TRANSPORTS as "module:function" and imported
only when used, so a MAVLink transport plugs in with one line and its own module.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable, Sequence

from etgoa.experiments.executors import executor_for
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


class EpisodeRunner:
    """Runs batches of tasks on one executor; records come back in task order whatever ran them.

    With no scheduler: jobs <= 1 runs in this process, otherwise a local pool of `jobs` processes.
    With `scheduler` ("local", or the address of a running Dask scheduler) the episodes go to a Dask
    distributed cluster (executors.py); the records are the same, timings aside.
    """

    def __init__(self, specs: Sequence[MissionSpec], transport_name: str = "inprocess", jobs: int = 1,
                 progress: bool = True, scheduler: str | None = None):
        transport(transport_name)  # fail early on an unknown name
        self.specs, self.transport_name, self.jobs, self.progress = list(specs), transport_name, jobs, progress
        self.executor = executor_for(self.specs, transport_name, jobs, scheduler)

    def describe(self) -> str:
        """Where the episodes ran, for results.json's timing block."""
        return self.executor.describe()

    def __enter__(self) -> "EpisodeRunner":
        self.executor.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.executor.__exit__(*exc)

    def run(self, tasks: Sequence[Task], label: str = "episodes") -> list[dict]:
        results: list[dict | None] = [None] * len(tasks)
        with Progress(len(tasks), label, enabled=self.progress) as bar:
            for k, rec in self.executor.map_unordered(enumerate(tasks)):
                results[k] = rec
                bar.update()
        return results  # type: ignore[return-value]


def run_tasks(specs: Sequence[MissionSpec], tasks: Sequence[Task], transport_name: str = "inprocess",
              jobs: int = 1, label: str = "episodes", progress: bool = True,
              scheduler: str | None = None) -> list[dict]:
    """One batch on an executor of its own."""
    with EpisodeRunner(specs, transport_name, jobs, progress, scheduler) as runner:
        return runner.run(tasks, label)
