"""The compiled path against the numpy reference: the same rule bit for bit on shared uniforms, the same
outcome distribution per goal and class on its own draws, the same tables, and a comparison that does
notice a transition rule changed in one path."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("numba")

from companion import map_kernel, rollout_kernel  # noqa: E402
from companion import rollouts as numpy_rollouts  # noqa: E402
from companion.core import EtGoaCore  # noqa: E402
from companion.rollouts import simulate  # noqa: E402
from mission_specs import Episode, load_spec  # noqa: E402
from mission_specs.model.agent_view import AgentView  # noqa: E402
from mission_specs.model.kernel import N_ACTIONS, noise_offsets  # noqa: E402
from mission_specs.model.navigation import navigation_policies  # noqa: E402
from mission_specs.model.policies import spec_policies  # noqa: E402
from mission_specs.model.chart import a_priori_map  # noqa: E402
from mission_specs.model.seeds import agent_rng  # noqa: E402
from tests.support import ROOT, STATIC  # noqa: E402

Z = 6.0  # per class: two-sided p 2e-9 each, so the ~40 classes below cannot flake on fixed seeds


@pytest.fixture(scope="module")
def assessed():
    """A core on the static experiment map with the probabilistic belief loaded into its model: 25 sampled
    maps, each with its own motion noise."""
    spec = load_spec(STATIC)
    spec = dataclasses.replace(spec, episode=Episode(steps=250, delivery_budget=250))
    policies = spec_policies(spec)
    view = AgentView.of(spec)
    core = EtGoaCore(view, policies, agent_rng(0), "etgoa")
    start = view.world.start
    core.belief = core.new_belief(a_priori_map(spec, 0))
    core.belief.load(core.model, np.random.default_rng(1))
    return core, core.model.grid.cell(*start)


def _certain(core):
    m = dataclasses.replace(core.model)
    m.set_map(core.belief.hazards)
    return m


def test_shared_uniforms_give_the_numpy_paths_results_bit_for_bit(assessed):
    core, cell = assessed
    for model in (core.model, _certain(core), navigated(core, cell, "straight")):
        for steps, budget, hits in ((250, 250, 0), (60, 40, 2)):
            n = 400
            ref = simulate(model, cell, hits, [0, 1, 2], n, steps, budget, np.random.default_rng(5))
            u = np.random.default_rng(5).random((2, steps, 3 * n), dtype=np.float32)  # what simulate drew
            for parallel in (False, True):
                got = rollout_kernel.simulate_compiled(model, cell, hits, [0, 1, 2], n, steps, budget, None,
                                                       uniforms=u, parallel=parallel)
                for f in ("delivered", "final_hits", "done_step"):
                    assert np.array_equal(getattr(ref, f), getattr(got, f)), f
                # reaching after breaking is read off the numpy path but never simulated here
                reach = np.where(ref.reach_step <= ref.done_step, ref.reach_step, steps + 1)
                assert np.array_equal(reach, got.reach_step)
                running = np.arange(1, steps + 1)[:, None] <= ref.done_step[None]
                assert np.array_equal(ref.path[running], got.path[running])
                assert np.array_equal(ref.map_offset, got.map_offset)
            assert 0.05 < ref.delivered.mean() < 0.95 and (ref.final_hits >= model.breaking_hits).any()


def outcome_classes(ro, steps: int, breaking: int) -> dict[str, np.ndarray]:
    """Per rollout, its class in each outcome the GOA bins (and how it ended): name -> class index."""
    ended_how = np.where(ro.delivered, 0, np.where(ro.final_hits >= breaking, 1, 2))  # delivered, broken, other
    time_bin = np.where(ro.delivered, np.searchsorted([15, 25, 35, 50], ro.reach_step), 5)
    return {"delivered": ro.delivered.astype(int), "crater_hits": ro.final_hits, "ended": ended_how,
            "time": time_bin}


def disagreements(a, b, steps: int, breaking: int) -> list[str]:
    """Classes (per goal and outcome) whose shares differ by more than Z standard errors of a
    two-proportion test."""
    bad = []
    for j, g in enumerate(a.goals):
        ca = outcome_classes(a, steps, breaking)
        cb = outcome_classes(b, steps, breaking)
        cols = a.columns(j)
        for name in ca:
            x, y = ca[name][cols], cb[name][cols]
            for k in np.union1d(x, y):
                p1, p2 = (x == k).mean(), (y == k).mean()
                p = (p1 + p2) / 2
                se = np.sqrt(max(p * (1 - p), 1e-12) * 2 / len(x))
                if abs(p1 - p2) > Z * se:
                    bad.append(f"goal {g} {name}={k}: {p1:.4f} vs {p2:.4f} (z {abs(p1 - p2) / se:.1f})")
    return bad


STEPS, BUDGET, N = 80, 60, 20_000


def navigated(core, cell, navigation: str):
    """The core's model driving by `navigation` (mission_specs.model.navigation), every leg starting at `cell`."""
    m = dataclasses.replace(core.model)
    here = tuple(int(v) for v in m.grid.xy(cell))
    m.policies = navigation_policies(m.grid, core.view.goal_table.xy, [here] * len(core.view.goals), core.policies,
                                     navigation)
    return m


@pytest.mark.parametrize("navigation", ["policy", "straight"])
@pytest.mark.parametrize("hits", [0, 4])  # at 4 the next hit breaks: the breaking rule decides many rollouts
def test_own_draws_give_the_same_outcome_distribution_per_goal_and_class(assessed, hits, navigation):
    core, cell = assessed
    model = navigated(core, cell, navigation)
    ref = simulate(model, cell, hits, [0, 1, 2], N, STEPS, BUDGET, np.random.default_rng(11))
    got = rollout_kernel.simulate_compiled(model, cell, hits, [0, 1, 2], N, STEPS, BUDGET, np.random.default_rng(12))
    assert disagreements(ref, got, STEPS, model.breaking_hits) == []
    again = rollout_kernel.simulate_compiled(model, cell, hits, [0, 1, 2], N, STEPS, BUDGET,
                                             np.random.default_rng(12), parallel=True)
    assert np.array_equal(again.delivered, got.delivered)  # threads do not change a seeded result


def test_the_straight_line_model_is_not_the_grid_policy(assessed):
    """The comparison above, between the two navigation models on one path, tells them apart: the
    straight-line rollouts are a different driver, not the grid policy under another name."""
    core, cell = assessed
    a = simulate(navigated(core, cell, "policy"), cell, 0, [0, 1, 2], N, STEPS, BUDGET, np.random.default_rng(11))
    b = simulate(navigated(core, cell, "straight"), cell, 0, [0, 1, 2], N, STEPS, BUDGET, np.random.default_rng(11))
    assert disagreements(a, b, STEPS, core.model.breaking_hits)


@pytest.mark.parametrize("hits", [0, 4])
def test_the_comparison_fails_when_one_paths_rule_is_altered(assessed, monkeypatch, hits):
    """The numpy path with its dust slip dropped (the compiled one keeps it) must be told apart."""
    core, cell = assessed

    def no_dust_slip(cells, actions, act_offset, dust_offset, in_dust, next_cell, map_offset=None):
        a = (actions + act_offset) & (N_ACTIONS - 1)
        return np.take(next_cell.reshape(-1), cells * N_ACTIONS + a)

    monkeypatch.setattr(numpy_rollouts, "step_cells", no_dust_slip)
    ref = simulate(core.model, cell, hits, [0, 1, 2], N, STEPS, BUDGET, np.random.default_rng(11))
    got = rollout_kernel.simulate_compiled(core.model, cell, hits, [0, 1, 2], N, STEPS, BUDGET,
                                           np.random.default_rng(12))
    assert disagreements(ref, got, STEPS, core.model.breaking_hits)


def test_noise_inputs_match_noise_offsets():
    u = np.random.default_rng(0).random(200_000, dtype=np.float32)
    for p in (0.1, 0.5, 1e-7, 0.0, np.linspace(0, 1, 200_000)):
        pa, inv = rollout_kernel.noise_inputs(p, len(u))
        mine = np.where(u < pa, np.minimum((u * inv).astype(np.int32), 2) + 1, 0)
        assert np.array_equal(mine, noise_offsets(u, p))


def test_hazard_spans_are_the_cells_map_tables_count():
    """`map_kernel._all_spans`, which every compiled table is stamped from, against `MapTables` (its own
    per-cell distance test): hazards on and off whole cells, of several radii, partly off the grid."""
    from mission_specs.model.kernel import Grid, MapTables

    rng = np.random.default_rng(3)
    W, H, fov = 50, 40, 3.0
    for _ in range(10):
        xy = np.column_stack([rng.uniform(-3, W + 3, 30), rng.uniform(-3, H + 3, 30)])
        xy[:15] = np.round(xy[:15])  # on whole cells, where a cell at exactly r decides the strict test
        rows = np.column_stack([xy, rng.choice([0.5, 1.5, 2.0, 2.7, 3.0], 30), np.zeros(30)])
        ref = MapTables.build(Grid(W, H), rows, fov)
        for extra, strict, want in ((0.0, True, ref.in_crater), (fov, False, ref.craters_fov)):
            counts = np.zeros(W * H, np.int64)
            xs, los, his, start = map_kernel._all_spans(rows, extra, strict, W, H)
            for e in range(start[-1]):
                counts[xs[e] * H + los[e]:xs[e] * H + his[e] + 1] += 1
            assert np.array_equal(counts if not strict else counts > 0, np.asarray(want).reshape(-1)), (extra, strict)


def _path_in_child(env: dict, code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**os.environ, **env}, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_without_numba_or_when_told_the_numpy_path_runs():
    probe = ("import companion.rollout_kernel as k; print(k.AVAILABLE, k.compiled_path())")
    assert _path_in_child({"ETGOA_ROLLOUTS": "numpy"}, probe) == "True False"
    assert _path_in_child({"ETGOA_ROLLOUTS": "auto"}, probe) == "True True"
    blocked = "import sys; sys.modules['numba'] = None\n" + probe  # as if numba were not installed
    assert _path_in_child({"ETGOA_ROLLOUTS": "compiled"}, blocked) == "False False"
