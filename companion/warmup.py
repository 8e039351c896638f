"""Warming the assessment before the companion takes a frame: no compile, and no cold first pass, in flight.

On the compiled path the kernels are compiled on a process's first start and loaded from numba's disk
cache (`cache=True`) after that; either way it happens here, before the first frame is handled. One
throwaway assessment of the mission's own size at its start then runs every array shape and dtype the
first real one meets, so the first in-flight assessment costs what the later ones do.
"""
from __future__ import annotations

import logging
import time

import numpy as np

from mission_specs.model.agent_view import AgentView
from mission_specs.model.observation import Observation

log = logging.getLogger("companion.warmup")


def warm(view: AgentView, policies, chart: np.ndarray) -> dict:
    """Compile or load the kernels, then assess once from the start, on a throwaway generator and the
    a-priori map `chart` (any episode's: only the shapes matter); the times."""
    from companion import belief_kernel, experience, goa_kernel, map_kernel, rollout_kernel, watch_kernel
    from companion.core import EtGoaCore

    t0 = time.perf_counter()
    compiled = rollout_kernel.compiled_path()
    if compiled:
        rollout_kernel.warm()
        map_kernel.warm()
        belief_kernel.warm()
        experience.warm()
        goa_kernel.warm()
        watch_kernel.warm()
    t1 = time.perf_counter()
    core = EtGoaCore(view, policies, np.random.default_rng(0), "etgoa")
    x, y = view.world.start
    core.reset(Observation(0, int(x), int(y), 0, 0, 0, False, False), chart)
    t2 = time.perf_counter()
    times = {"path": "compiled" if compiled else "numpy", "kernels_s": t1 - t0, "first_assessment_ms": 1e3 * (t2 - t1)}
    log.info("assessment warm: %s path, kernels %.2f s, a first assessment %.1f ms", times["path"],
             times["kernels_s"], times["first_assessment_ms"])
    return times
