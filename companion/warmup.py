"""Warming the assessment before the companion takes a frame: no compile, and no cold first pass, in flight.

On the compiled path the kernels are compiled on a process's first start and loaded from numba's disk
cache (`cache=True`) after that; either way it happens here, before the first frame is handled. One
throwaway assessment of the mission's own size at its start then runs every array shape and dtype the
first real one meets, and two re-assessments after it grow the heap to what an assessment holds live, with
the allocator told to keep what is freed (`companion.allocator`), so the first in-flight assessment costs
what the later ones do.
"""
from __future__ import annotations

import importlib
import logging
import time

import numpy as np

from mission_specs.model.agent_view import AgentView
from mission_specs.model.observation import Observation

log = logging.getLogger("companion.warmup")
WARM_REASSESSMENTS = 2  # after the reset's assessment: one was enough in every measured run
# every module of compiled kernels an assessment or a step calls: the one list the companion, the experiments'
# workers, the benchmarks and scripts/test warm (each copy of it had come to leave out a different module)
KERNEL_MODULES = ("rollout_kernel", "map_kernel", "belief_kernel", "experience", "goa_kernel", "watch_kernel",
                  "sighting_kernel")


def kernel_modules() -> list:
    return [importlib.import_module(f"companion.{name}") for name in KERNEL_MODULES]


def warm_kernels() -> None:
    """Compile every kernel, or load it from numba's disk cache (each module's `warm`; nothing without numba)."""
    for module in kernel_modules():
        module.warm()


def warm(view: AgentView, policies, chart: np.ndarray) -> dict:
    """Compile or load the kernels, then assess once from the start, on a throwaway generator and the
    a-priori map `chart` (any episode's: only the shapes matter); the times."""
    from companion import rollout_kernel
    from companion.allocator import keep_freed_memory
    from companion.core import EtGoaCore

    t0 = time.perf_counter()
    kept = keep_freed_memory()
    compiled = rollout_kernel.compiled_path()
    if compiled:
        warm_kernels()
    t1 = time.perf_counter()
    core = EtGoaCore(view, policies, np.random.default_rng(0), "etgoa")
    x, y = view.world.start
    start = Observation(0, int(x), int(y), 0, 0, 0, False, False)
    core.reset(start, chart)
    t2 = time.perf_counter()
    # a new core's first re-assessments allocate while the last one's arrays are alive: measured, the first
    # re-assessment of a mission took 1.6-1.7x the later ones when only the reset had run here
    for _ in range(WARM_REASSESSMENTS):
        core.assess_now(start, "warm-up")
    t3 = time.perf_counter()
    times = {"path": "compiled" if compiled else "numpy", "kernels_s": t1 - t0, "first_assessment_ms": 1e3 * (t2 - t1),
             "reassessments_ms": 1e3 * (t3 - t2), "allocator_kept": kept}
    log.info("assessment warm: %s path, kernels %.2f s, a first assessment %.1f ms, %d more %.1f ms (%s)",
             times["path"], times["kernels_s"], times["first_assessment_ms"], WARM_REASSESSMENTS,
             times["reassessments_ms"], "freed memory kept" if kept else "the allocator as it is: not glibc")
    return times
