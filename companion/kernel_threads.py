"""The kernels' threads: one assessment's long loops split over the cores by Python threads.

A loop that pays to spread (the rollouts, the samples' inside tables and counts in view) is one serial
numba kernel compiled with `nogil=True` whose last two arguments are (part, parts): it runs iterations
part, part + parts, part + 2 parts, ... `spread` runs part 0 on the calling thread and the others on a
small pool, each call outside the GIL. numba's `parallel=True` gave the same split, but compiled every such
kernel a second time with its parfor passes: about 25 s of a 55 s first start (docs/speed.md). Iterations
write only their own slices and each draws from its own stream, so the results do not depend on the split.

Interleaved parts rather than halves: the rollouts of one goal tend to end at similar steps and those of
another goal later, so contiguous halves would give one thread most of the work.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux: every core counts
        return os.cpu_count() or 1


_state = {"count": _cores(), "pool": None, "workers": 0}
_lock = threading.Lock()


def threads() -> int:
    """Threads one spread loop uses (the calling one included)."""
    return _state["count"]


def use_threads(n: int) -> None:
    """Cap the threads, e.g. to 1 in experiment workers that already fill the cores (at most the cores this
    process may run on)."""
    _state["count"] = max(1, min(int(n), _cores()))


def _pool(workers: int) -> ThreadPoolExecutor:
    with _lock:
        if _state["pool"] is None or _state["workers"] < workers:
            old = _state["pool"]
            _state["pool"], _state["workers"] = ThreadPoolExecutor(workers, thread_name_prefix="etgoa-kernel"), workers
            if old is not None:
                old.shutdown(wait=False)
        return _state["pool"]


def _forget_pool() -> None:
    # a forked child (a process pool's worker) inherits the pool object but none of its threads: work handed
    # to it would wait for ever
    _state["pool"], _state["workers"] = None, 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def spread(kernel, *args, parts: int | None = None) -> None:
    """kernel(*args, part, parts) for every part, part 0 here and the others on the pool; returns when all
    have, raising the first error any part raised."""
    n = threads() if parts is None else max(1, int(parts))
    if n == 1:
        kernel(*args, 0, 1)
        return
    pool = _pool(n - 1)
    others = [pool.submit(kernel, *args, part, n) for part in range(1, n)]
    try:
        kernel(*args, 0, n)
    finally:
        # every part writes into the caller's arrays: none may still run when the caller reads them
        errors = [f.exception() for f in others]
    for e in errors:
        if e is not None:
            raise e
