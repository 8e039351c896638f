"""The compiled rollout path: `simulate`'s transition rule in one numba loop per rollout, with early ends.

The numpy path (`companion.rollouts.simulate`) steps all G x n rollouts together for the whole
horizon and reads hits, reaching and ending off the path afterwards; it draws every uniform up
front. Here each rollout is stepped alone and stops at its first end (reached, or broken), so it
draws only the uniforms it uses. The rule per step is the kernel's (`mission_specs.model.kernel`):

    a = (policy[g, c] + act_offset(u_a; p_a) + in_dust[m, c] * dust_offset(u_d; p_d)) & 3,   c = next[c, a]
    offset(u; p) = min(floor(u * 3 / p), 2) + 1  if u < p  else 0          (uniforms in float32)

then a hit when the new cell is inside a crater, an end at the first step with hits >= breaking
or the goal within reach, delivered when reaching came first and within the budget.

Two sources of uniforms share that one step function:

    drawn      each rollout its own SplitMix64 stream, seeded from (one draw of the caller's
               generator, rollout index), two 24-bit uniforms per 64-bit output: the results do
               not depend on how the rollouts are split over threads
    given      the (2, T, N) float32 uniforms `simulate` would draw: the same path, bit for bit
               (the test of the transition rule; `reach_step` differs only where the rollout
               broke before it reached, which no reader of `Rollouts` looks at)

numba is optional: without it `AVAILABLE` is False and the core keeps the numpy path.
"""
from __future__ import annotations

import numpy as np

from companion import kernel_threads

try:
    import numba
    from numba import njit
    AVAILABLE = True
except ImportError:  # the onboard install without the `fast` extra
    AVAILABLE = False

PARALLEL_MIN_STEPS = 20_000  # rollouts x horizon below which starting the threads costs more than they save
# Threads pay only with a core to spare: on this 2-core machine with other work on it (load average 7)
# two threads took twice one thread's time for 3 x 1000 x 250 rollouts (a thread's share waits for a core);
# on it quiet they took 0.75-1.0 of it (docs/speed.md, "The compiled rollout path"). So a batch goes parallel only
# while the 1-minute load average leaves a core idle; `LOAD_AWARE = False` (the benchmark's two-thread
# column) skips the check. Results do not depend on it: each rollout has its own stream.
LOAD_AWARE = True


if AVAILABLE:
    _M64 = np.uint64(0xFFFFFFFFFFFFFFFF)
    _GAMMA = np.uint64(0x9E3779B97F4A7C15)
    _F24 = np.float32(1.0 / 16777216.0)

    @njit(cache=True, inline="always")
    def _mix(z):
        # SplitMix64's finaliser (Steele, Lea, Flood 2014): every output bit depends on every state bit
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))

    @njit(cache=True, inline="always")
    def _offset(u, p, inv3p):
        if u < p:
            return min(np.int32(u * inv3p), 2) + 1
        return 0

    @njit(cache=True, inline="always")
    def _step(c, action, ua, ud, pa, inv_a, pd, inv_d, dusty, next_cell):
        a = action + _offset(ua, pa, inv_a)
        if dusty:
            a += _offset(ud, pd, inv_d)
        return next_cell[c * 4 + (a & 3)]

    @njit(cache=True, inline="always")
    def _one(i, start, hits0, goal_off, map_off, noise_of, pa, inv_a, pd, inv_d, policy, reach, next_cell, in_dust,
             in_crater, breaking, steps, budget, seed, uniforms, path, delivered, final_hits, reach_step, done_step):
        """Rollout i to its first end; uniforms[0] empty means draw them from rollout i's own stream. Its motion
        noise is entry noise_of[i] of (pa, inv_a, pd, inv_d): its map's."""
        state = _mix(seed + np.uint64(i) * _GAMMA)
        e = noise_of[i]
        given = uniforms.shape[1] > 0
        c, h, k = start, hits0, 0
        reached, broke = False, False
        while k < steps and not (reached or broke):
            if given:
                ua, ud = uniforms[0, k, i], uniforms[1, k, i]
            else:
                state += _GAMMA
                z = _mix(state)
                ua = np.float32(z >> np.uint64(40)) * _F24
                ud = np.float32((z >> np.uint64(16)) & np.uint64(0xFFFFFF)) * _F24
            c = _step(c, policy[goal_off[i] + c], ua, ud, pa[e], inv_a[e], pd[e], inv_d[e],
                      in_dust[map_off[i] + c], next_cell)
            k += 1
            path[i, k - 1] = c
            h += in_crater[map_off[i] + c]
            broke = h >= breaking
            reached = reach[goal_off[i] + c]
        for j in range(k, steps):  # an ended rollout stays where it ended: the predictive masks it anyway
            path[i, j] = c
        never = steps + 1
        reach_step[i] = k if reached else never
        delivered[i] = reached and not broke and k <= budget
        final_hits[i] = min(h, breaking)
        done_step[i] = k

    @njit(cache=True, nogil=True)
    def _rollouts(start, hits0, goal_off, map_off, noise_of, pa, inv_a, pd, inv_d, policy, reach, next_cell, in_dust,
                  in_crater, breaking, steps, budget, seed, uniforms, path, delivered, final_hits, reach_step,
                  done_step, part, parts):
        """Rollouts part, part + parts, ... (`companion.kernel_threads.spread`; all of them with (0, 1))."""
        for i in range(part, goal_off.shape[0], parts):
            _one(i, start, hits0, goal_off, map_off, noise_of, pa, inv_a, pd, inv_d, policy, reach, next_cell,
                 in_dust, in_crater, breaking, steps, budget, seed, uniforms, path, delivered, final_hits, reach_step,
                 done_step)


def threads() -> int:
    """Threads a spread rollout batch may use (1 without numba)."""
    return kernel_threads.threads() if AVAILABLE else 1


def use_threads(n: int) -> None:
    """Cap the kernels' threads, e.g. to 1 in experiment workers that already fill the cores."""
    kernel_threads.use_threads(n)


def noise_inputs(p, N: int) -> tuple[np.ndarray, np.ndarray]:
    """(p, 3 / p) per rollout in float32, computed as `noise_offsets` computes them, so the two paths
    compare u < p and truncate u * 3 / p on the same float32 numbers."""
    if np.ndim(p) == 0:
        if p <= 1e-300:
            return np.zeros(N, np.float32), np.zeros(N, np.float32)
        # numpy multiplies float32 uniforms by the Python float 3 / p rounded to float32, and compares
        # with p rounded to float32
        return np.full(N, p, np.float32), np.full(N, 3.0 / p, np.float32)
    p = np.asarray(p, np.float32)
    return p, (3.0 / np.where(p > 0, p, 1.0)).astype(np.float32)


NO_UNIFORMS = np.zeros((2, 0, 0), np.float32)
_scalar: dict = {}


def _scalar_noise(p_a: float, p_d: float) -> tuple:
    """`noise_inputs` of one map's (p_a, p_d), one entry each: kept per pair (a mission has one or two)."""
    key = (float(p_a), float(p_d))
    if key not in _scalar:
        if len(_scalar) > 64:
            _scalar.clear()
        _scalar[key] = tuple(a[:1] for p in key for a in noise_inputs(p, 1))
    return _scalar[key]


def run(model, cell: int, hits: int, goals, n: int, steps: int, budget: int, seed: int,
        uniforms: np.ndarray | None = None, parallel: bool | None = None):
    """G * n rollouts as arrays: (path (N, T), delivered, final_hits, reach_step, done_step, map_off (int32, the
    numpy path's dtype; None with one map))."""
    C = model.grid.n_cells
    M = 0 if model.sampled is None else model.sampled.n_maps
    goal_off, map_of, map_off, map_off32 = _layout(tuple(np.asarray(goals).tolist()), n, M, C)
    N = len(goal_off)
    # (p, 3 / p) in float32 per map (one entry with one map), read through each rollout's map (`map_of`)
    if model.sampled is None:
        t = model.tables
        pa, inv_a, pd, inv_d = _scalar_noise(model.action_noise, model.dust_slip)
    else:
        t = model.sampled
        p, inv = noise_inputs(np.asarray(model.noise, np.float64), M)  # both noises at once: (2, M) each
        pa, pd, inv_a, inv_d = p[0], p[1], inv[0], inv[1]
    path = np.empty((N, steps), np.int32)
    delivered = np.empty(N, np.bool_)
    final_hits, reach_step, done_step = (np.empty(N, np.int64) for _ in range(3))
    if parallel is None:  # the step count first: the load average costs more than a small batch's glue
        parallel = N * steps >= PARALLEL_MIN_STEPS and threads() > 1 and (not LOAD_AWARE or _core_to_spare())
    # the dtypes the model holds anyway (no copies), and the ones `warm` compiles for
    kernel_threads.spread(
        _rollouts, np.int64(cell), np.int64(hits), goal_off, map_off, map_of, pa, inv_a, pd, inv_d,
        _flat(model.policies, np.int8), _flat(model.reach, np.bool_), _flat(model.next_cell, np.int32),
        _flat(t.in_dust, np.bool_), _flat(t.in_crater, np.bool_), np.int64(model.breaking_hits), np.int64(steps),
        np.int64(budget), np.uint64(seed),
        NO_UNIFORMS if uniforms is None else np.ascontiguousarray(uniforms, np.float32), path, delivered, final_hits,
        reach_step, done_step, parts=None if parallel else 1)
    return path, delivered, final_hits, reach_step, done_step, (None if model.sampled is None else map_off32)


_load_checked = [0.0, True]  # (when, answer): the load average changes over seconds, not per batch


def _core_to_spare() -> bool:
    import os
    import time

    now = time.monotonic()
    if now - _load_checked[0] > 1.0:
        try:
            _load_checked[1] = os.getloadavg()[0] <= (os.cpu_count() or 1) - 1.0
        except OSError:  # no load average on this platform: let the threads run
            _load_checked[1] = True
        _load_checked[0] = now
    return _load_checked[1]


_layouts: dict = {}


def _layout(goals: tuple, n: int, M: int, C: int):
    """(goal offset, sampled map, map offset) per rollout, the same for every assessment of a mission: kept
    (not marked read-only: numba would compile a read-only signature apart, past the warm-up)."""
    key = (goals, n, M, C)
    if key not in _layouts:
        G = len(goals)
        goal_off = np.repeat(np.asarray(goals, np.int64) * C, n)
        map_of = np.tile(np.arange(n) % M, G) if M else np.zeros(G * n, np.int64)
        map_off = (map_of * C).astype(np.int64)
        if len(_layouts) > 64:  # a long-lived process that met many shapes
            _layouts.clear()
        _layouts[key] = goal_off, map_of, map_off, map_off.astype(np.int32)
    return _layouts[key]


def _flat(a: np.ndarray, dtype) -> np.ndarray:
    if isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous:
        return a.ravel()  # a view: the model's tables are held in these dtypes already
    return np.ascontiguousarray(np.asarray(a).reshape(-1), dtype)


def warm() -> float:
    """Compile (or load from numba's cache) every kernel on a tiny model; returns the seconds it took."""
    import time

    from mission_specs.model.kernel import Grid

    t0 = time.perf_counter()
    if not AVAILABLE:
        return 0.0

    class _Tiny:  # the fields `run` reads, on a 2 x 2 grid
        grid = Grid(2, 2)
        next_cell = grid.next_cell_table()
        policies = np.zeros((1, 4), np.int8)
        reach = np.zeros((1, 4), bool)
        action_noise, dust_slip, breaking_hits = 0.1, 0.5, 5
        sampled = None

        class tables:
            in_dust = np.zeros(4, bool)
            in_crater = np.zeros(4, bool)

    for parallel in (False, True):
        run(_Tiny, 0, 0, [0], 2, 3, 3, 1, parallel=parallel)
        run(_Tiny, 0, 0, [0], 2, 3, 3, 1, uniforms=np.zeros((2, 3, 2), np.float32), parallel=parallel)
    return time.perf_counter() - t0



def simulate_compiled(model, cell: int, hits: int, goals, n: int, steps: int, budget: int, rng: np.random.Generator,
                      uniforms: np.ndarray | None = None, parallel: bool | None = None):
    """`companion.rollouts.simulate` on the compiled path: the same `Rollouts`, one draw of `rng` for the
    rollouts' own streams (or the given uniforms, and then `rng` is not touched)."""
    from companion.rollouts import Rollouts

    seed = 0 if uniforms is not None else int(rng.integers(0, 2 ** 63))
    goals = np.asarray(goals, np.int64)
    path, delivered, final_hits, reach_step, done_step, map_off = run(model, cell, hits, goals, n, steps, budget,
                                                                      seed, uniforms, parallel)
    return Rollouts(goals, n, path.T, delivered, final_hits, reach_step, done_step, map_off)


_announced: set = set()


def compiled_path(choice: str | None = None) -> bool:
    """Whether this process runs the compiled path: `ETGOA_ROLLOUTS` = auto (default: compiled when numba
    loads), compiled, or numpy (the reference). One log line per process says which."""
    import logging
    import os

    choice = (choice or os.environ.get("ETGOA_ROLLOUTS") or "auto").strip().lower()
    if choice not in ("auto", "compiled", "numpy"):
        raise ValueError(f"ETGOA_ROLLOUTS={choice!r}: expected auto, compiled or numpy")
    compiled = choice != "numpy" and AVAILABLE
    if choice not in _announced:
        _announced.add(choice)
        log = logging.getLogger("companion.rollouts")
        if compiled:
            log.info("rollouts: compiled path (numba %s, %d threads)", numba.__version__, threads())
        elif choice == "compiled":
            log.warning("rollouts: numpy path (numba cannot be imported: pip install 'etgoa[fast]')")
        else:
            log.info("rollouts: numpy path (%s)", "ETGOA_ROLLOUTS=numpy" if choice == "numpy" else "numba not installed")
    return compiled


def rollouts_for(compiled: bool):
    """The rollout function of a path: `simulate_compiled`, or the reference `companion.rollouts.simulate`."""
    from companion.rollouts import simulate

    return simulate_compiled if compiled else simulate
