"""Paired seeds, the in-process transport, and parallel == serial."""
import numpy as np
import pytest

from etgoa.experiments import runner
from etgoa.experiments.common import load_specs
from etgoa.experiments.inprocess_episode import TIMING_KEYS
from etgoa.experiments.maps import example_map

STRATEGIES = ("random", "goa", "etgoa", "periodic")


@pytest.fixture(scope="module")
def specs():
    return load_specs(["experiment1_static", "experiment1_dynamic"], rollouts=30)


def test_episode_seeds_are_stable_and_distinct_across_runs():
    assert runner.episode_seeds(3, 3) == [3 * 1_000_003, 3 * 1_000_003 + 1, 3 * 1_000_003 + 2]
    a, b = set(runner.episode_seeds(1, 1000)), set(runner.episode_seeds(2, 1000))
    assert len(a) == 1000 and not a & b


def test_tasks_pair_every_group_on_the_same_seeds():
    seeds = runner.episode_seeds(5, 4)
    tasks = runner.tasks_for([(0, s) for s in STRATEGIES] + [(1, "goa")], seeds)
    by_episode = {}
    for t in tasks:
        by_episode.setdefault(t.episode, set()).add(t.seed)
    assert all(len(v) == 1 for v in by_episode.values())
    assert [by_episode[i].pop() for i in range(4)] == seeds


def test_paired_design_gives_identical_maps_across_strategies(specs):
    seed = runner.episode_seed(9, 2)
    for spec in specs:
        maps = [example_map(spec, seed, s) for s in STRATEGIES]
        first = maps[0].phases[0].hazards
        assert len(first) > 0
        for m in maps[1:]:
            assert np.array_equal(m.phases[0].hazards, first)
    # the two environments share the map seed: the same a-priori map in static and dynamic
    assert np.array_equal(example_map(specs[0], seed, "goa").phases[0].hazards,
                          example_map(specs[1], seed, "goa").phases[0].hazards)
    # ... and a different episode seed gives a different world
    assert not np.array_equal(example_map(specs[0], seed + 1, "goa").phases[0].hazards, first)


def test_inprocess_record_has_the_transport_keys(specs):
    rec = runner.transport("inprocess")(specs[1], "etgoa", runner.episode_seed(0, 0))
    for key in ("seed", "strategy", "delivered", "broken", "steps", "hits", "goal", "assessments",
                "trigger_steps", "compute_ms", "initial_success_probability", "records"):
        assert key in rec
    assert rec["assessments"] == len(rec["records"]) == len(rec["trigger_steps"])
    assert rec["records"][0]["step"] == 0 and rec["records"][0]["trigger"] == "initial"
    assert rec["initial_success_probability"] == rec["records"][0]["success_probability"]
    assert rec["compute_ms"] == pytest.approx(sum(r["compute_ms"] for r in rec["records"]), abs=0.01)


def test_unknown_transport_is_refused(specs):
    with pytest.raises(ValueError, match="unknown transport"):
        runner.EpisodeRunner(specs, "carrier-pigeon")


def test_parallel_equals_serial(specs):
    tasks = runner.tasks_for([(0, "goa"), (1, "etgoa")], runner.episode_seeds(4, 3))
    strip = lambda recs: [{k: v for k, v in r.items() if k not in TIMING_KEYS}
                          | {"records": [{k: v for k, v in a.items() if k != "compute_ms"} for a in r["records"]]}
                          for r in recs]
    serial = runner.run_tasks(specs, tasks, jobs=1, progress=False)
    parallel = runner.run_tasks(specs, tasks, jobs=2, progress=False)
    assert strip(serial) == strip(parallel)
    assert [r["seed"] for r in serial] == [t.seed for t in tasks]


def test_a_warmed_worker_has_every_assessment_kernel_compiled():
    """A worker's first episode must not pay for a compile: after warm_worker the belief's and the
    experience buffer's kernels hold their signatures (checked in a fresh process, so no other test's
    episode has compiled them first)."""
    import subprocess
    import sys

    code = ("from etgoa.experiments.executors import warm_worker\n"
            "from companion import belief_kernel, experience, rollout_kernel\n"
            "assert rollout_kernel.compiled_path(), 'numpy path: nothing to warm'\n"
            "warm_worker(None)\n"
            "print(len(belief_kernel._tables.signatures), len(belief_kernel._base.signatures),"
            " len(experience._gather.signatures))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    if "numpy path" in out.stderr:
        pytest.skip("the compiled path is not available here")
    assert out.returncode == 0, out.stderr
    assert all(int(n) > 0 for n in out.stdout.split()), out.stdout


def test_a_pool_gets_each_world_whole_in_the_order_worlds_first_appear():
    from etgoa.experiments.executors import same_world

    seeds = runner.episode_seeds(4, 3)
    jobs = list(enumerate(runner.tasks_for([(0, "goa"), (1, "etgoa"), (0, "etgoa"), (1, "random")], seeds)))
    worlds = same_world(jobs)
    assert sorted(j for w in worlds for j, _ in w) == list(range(len(jobs)))  # every job once
    assert [(w[0][1].spec, w[0][1].seed) for w in worlds] == [(0, s) for s in seeds] + [(1, s) for s in seeds]
    for w in worlds:
        assert {(t.spec, t.seed) for _, t in w} == {(w[0][1].spec, w[0][1].seed)}
        assert [t.strategy for _, t in w] == (["goa", "etgoa"] if w[0][1].spec == 0 else ["etgoa", "random"])
