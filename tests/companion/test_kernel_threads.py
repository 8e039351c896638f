"""companion.kernel_threads: a loop split over Python threads covers every iteration once, waits for every
part, passes errors on, survives a fork, and the kernels it spreads run outside the GIL."""
import multiprocessing
import threading

import numpy as np
import pytest

from companion import kernel_threads, rollout_kernel


@pytest.fixture
def two_threads():
    before = kernel_threads.threads()
    kernel_threads.use_threads(2)
    if kernel_threads.threads() < 2:
        kernel_threads.use_threads(before)
        pytest.skip("this process may run on one core only")
    yield
    kernel_threads.use_threads(before)


def _mark(out, seen, part, parts):
    seen.append((part, parts, threading.get_ident()))
    for i in range(part, len(out), parts):
        out[i] += 1 + part


def test_every_iteration_once_parts_interleaved(two_threads):
    out, seen = np.zeros(11, np.int64), []
    kernel_threads.spread(_mark, out, seen)
    assert sorted((p, n) for p, n, _ in seen) == [(0, 2), (1, 2)]
    assert out.tolist() == [1 + (i % 2) for i in range(11)]
    # part 0 on the calling thread, the other on the pool
    here = threading.get_ident()
    assert [t == here for p, _, t in sorted(seen)] == [True, False]


def test_one_part_runs_here_alone(two_threads):
    out, seen = np.zeros(5, np.int64), []
    kernel_threads.spread(_mark, out, seen, parts=1)
    assert [(p, n, t) for p, n, t in seen] == [(0, 1, threading.get_ident())]
    assert out.tolist() == [1] * 5


def test_waits_for_the_other_parts_and_passes_their_error_on(two_threads):
    finished = []

    def part_fn(part, parts):
        if part == 1:
            threading.Event().wait(0.2)  # the pool's part ends after the caller's
            finished.append(part)
            raise ValueError("part 1 failed")
        finished.append(part)

    with pytest.raises(ValueError, match="part 1 failed"):
        kernel_threads.spread(part_fn)
    assert sorted(finished) == [0, 1]


def test_the_caller_part_error_still_waits_for_the_others(two_threads):
    finished = []

    def part_fn(part, parts):
        if part == 0:
            raise KeyError("caller's part")
        threading.Event().wait(0.2)
        finished.append(part)

    with pytest.raises(KeyError):
        kernel_threads.spread(part_fn)
    assert finished == [1]


def _spread_in_child(queue):
    out, seen = np.zeros(4, np.int64), []
    kernel_threads.spread(_mark, out, seen, parts=2)
    queue.put(out.tolist())


def test_a_forked_child_gets_its_own_pool(two_threads):
    kernel_threads.spread(_mark, np.zeros(2, np.int64), [])  # the parent's pool exists before the fork
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_spread_in_child, args=(queue,))
    child.start()
    child.join(30)
    if child.is_alive():
        child.kill()
        pytest.fail("spread in a forked child never returned (it handed work to the parent's threads)")
    assert queue.get(timeout=5) == [1, 2, 1, 2]


@pytest.mark.skipif(not rollout_kernel.AVAILABLE, reason="numba not installed")
def test_the_spread_kernels_release_the_gil():
    from companion import belief_kernel

    for kernel in (rollout_kernel._rollouts, belief_kernel._tables, belief_kernel._views):
        assert kernel.targetoptions.get("nogil") is True, kernel.py_func.__name__
