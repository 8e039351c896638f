"""The ET-GOA trigger and the four strategies, driven with hand-made observations."""
from __future__ import annotations

import numpy as np
import pytest

from companion.core import EtGoaCore
from mission_specs.model.observation import Observation
from mission_specs import Hazard
from sitl_sim.world import DeliveryWorld
from tests.support.specs import small_spec, straight_policies

FAR_GOALS = (("A", 14, 14), ("B", 14, 8))  # both at least 17 steps from the start (2, 2)


def make(strategy="etgoa", **kw):
    spec = small_spec(strategy=strategy, **kw)
    pol = straight_policies(spec)
    core = EtGoaCore(spec, pol, np.random.default_rng(0), strategy)
    world = DeliveryWorld(spec, pol)
    return spec, core, world


def start(core, world, seed=0):
    obs = world.reset(seed)
    return obs, core.reset(obs, world.initial_hazards)


def test_no_trigger_while_observations_match_a_certain_prediction():
    # no hazards, no noise: every rollout takes the same path and predicts 0 craters, 0 dust with certainty
    spec, core, world = make(action_noise=0.0)
    obs, dec = start(core, world)
    assert dec.trigger == "initial" and dec.goal == 0  # A and B tie (both certain) and are as close: lowest index
    assert dec.assessment.chosen_assessment.success_probability == 1.0
    steps = 0
    while True:
        obs = world.step(dec.goal)
        if obs.reached:
            break
        dec = core.update(obs)
        steps += 1
        assert dec.assessment is None and dec.si == {"craters": 1.0, "dust": 1.0}
    assert steps >= 5 and len(core.history) == 1


def test_surprise_when_a_count_the_model_gave_zero_probability_appears():
    spec, core, world = make(action_noise=0.0)
    obs, dec = start(core, world)
    for _ in range(2):
        obs = world.step(dec.goal)
        dec = core.update(obs)
        assert dec.assessment is None
    obs = world.step(dec.goal)
    crater = Hazard("crater", obs.x + 2.0, obs.y, 1.0)
    seen = Observation(obs.step, obs.x, obs.y, craters=1, dust=0, hits=0, in_dust=False, crater_hit=False,
                       detections=(crater,))
    dec = core.update(seen)
    assert dec.trigger == "surprise"
    assert dec.si["craters"] == 0.0 and dec.si["dust"] == 1.0
    assert dec.assessment.step == obs.step and dec.assessment.si == {"craters": 0.0, "dust": 1.0}
    # the belief took the detection in, and the re-assessment ran on it
    assert any(np.allclose(h, [crater.x, crater.y, crater.r, 0]) for h in core.model.tables.hazards)
    assert core.t_assess == obs.step


def test_the_evidence_trigger_needs_a_second_unpredicted_count_to_fire():
    # 50 rollouts: an unpredicted count is read as SI 1/51 (e = 3.6), so it takes three in a row
    # to reach 1 / 0.05 = 20 (3.6^2 = 12.8, 3.6^3 = 45.5)
    spec, core, world = make(action_noise=0.0, trigger="evidence")
    obs, dec = start(core, world)
    fired = []
    for _ in range(3):
        obs = world.step(dec.goal)
        crater = Hazard("crater", obs.x + 2.0, obs.y, 1.0)
        dec = core.update(Observation(obs.step, obs.x, obs.y, craters=1, dust=0, hits=0, in_dust=False,
                                      crater_hit=False, detections=(crater,)))
        fired.append(dec.trigger)
        assert dec.si["craters"] == 0.0
    assert fired == [None, None, "surprise"]
    assert dec.assessment.evidence["craters"] >= 20 > dec.assessment.evidence["dust"]  # what fired it, kept
    assert core.trigger.levels() == {"craters": 1.0, "dust": 1.0}  # restarted by the assessment


def test_surprise_respects_each_marginals_delta():
    spec, core, world = make(action_noise=0.0, extra="")
    core.delta = {"craters": 0.0, "dust": 0.05}  # 0 craters ... SI = 0 <= 0 still triggers
    obs, dec = start(core, world)
    obs = world.step(dec.goal)
    dec = core.update(Observation(obs.step, obs.x, obs.y, 0, 2, 0, False, False))
    assert dec.trigger == "surprise" and dec.si["dust"] == 0.0


def test_exhausted_past_the_horizon():
    spec, core, world = make(action_noise=0.0, horizon=5, goals=FAR_GOALS)
    obs, dec = start(core, world)
    for k in range(1, 8):
        obs = world.step(dec.goal)
        dec = core.update(obs)
        if k <= 5:
            assert dec.assessment is None, k
        elif k == 6:
            assert dec.trigger == "exhausted" and dec.si == {"craters": None, "dust": None}
        else:
            assert dec.assessment is None  # a fresh prediction covers step 7
    assert [r.step for r in core.history] == [0, 6]


def test_goa_strategy_never_reassesses():
    spec, core, world = make("goa", action_noise=0.0, horizon=5, goals=FAR_GOALS)
    obs, dec = start(core, world)
    for _ in range(12):  # surprising counts, and past the horizon
        obs = world.step(dec.goal)
        dec = core.update(Observation(obs.step, obs.x, obs.y, 7, 7, 0, False, False))
        assert dec.assessment is None
    assert len(core.history) == 1 and core.history[0].trigger == "initial"


def test_periodic_strategy_reassesses_every_period_steps():
    spec, core, world = make("periodic", action_noise=0.0, period=4, goals=FAR_GOALS)
    obs, dec = start(core, world)
    for _ in range(13):
        obs = world.step(dec.goal)
        dec = core.update(obs)
    assert [(r.step, r.trigger) for r in core.history] == [(0, "initial"), (4, "periodic"), (8, "periodic"),
                                                            (12, "periodic")]


def test_random_strategy_never_assesses():
    spec, core, world = make("random", action_noise=0.0, goals=FAR_GOALS)
    obs, dec = start(core, world)
    goal = dec.goal
    assert dec.assessment is None and goal in (0, 1)
    for _ in range(10):
        obs = world.step(dec.goal)
        dec = core.update(Observation(obs.step, obs.x, obs.y, 9, 9, 0, False, False))
        assert dec.assessment is None and dec.goal == goal and not dec.changed
    assert core.history == []


def test_goal_choice_prefers_the_safer_goal():
    # craters along the diagonal, A's way to (14, 14); B's way, below it, is clear: B must win
    hazards = "craters = [" + ", ".join(f"[{k}, {k}, 1.5]" for k in range(5, 14)) + "]"
    spec, core, world = make(action_noise=0.1, goals=FAR_GOALS, hazards=hazards, breaking_hits=2, rollouts=200)
    obs, dec = start(core, world)
    by_goal = {g.name: g.success_probability for g in dec.assessment.goals}
    assert by_goal["B"] > by_goal["A"]
    assert dec.goal == 1


@pytest.mark.parametrize("strategy", ["etgoa", "goa", "periodic", "random"])
def test_the_core_is_deterministic_for_a_seed(strategy):
    runs = []
    for _ in range(2):
        spec, core, world = make(strategy, action_noise=0.1, goals=FAR_GOALS)
        obs, dec = start(core, world, seed=5)
        trace = [dec.goal]
        for _ in range(15):
            obs = world.step(dec.goal)
            if world.done:
                break
            dec = core.update(obs)
            trace.append((dec.goal, dec.trigger, tuple(sorted(dec.si.items(), key=str))))
        runs.append((trace, [(r.step, r.chosen, [g.success_probability for g in r.goals]) for r in core.history]))
    assert runs[0] == runs[1]


def test_experience_buffer_holds_only_rollouts_still_running():
    # noiseless and empty: every rollout reaches A (12, 2) at step 9, at (11, 2) within reach 1.
    # The vehicle is not observed at the step it arrives, so step 9 has no prediction left.
    spec, core, world = make(action_noise=0.0)
    obs, dec = start(core, world)
    p = core.predictions
    assert dec.goal == 0
    assert list(p.alive[:10]) == [50] * 8 + [0, 0]
    assert p.covers(8) and not p.covers(9)
    # so a rover still on its way at step 9 (it slipped, say) finds the predictions ran out
    late = Observation(9, 10, 2, 0, 0, 0, False, False)
    assert core.update(late).trigger == "exhausted"


def _outlook_core(outlook="choice"):
    """A core after its initial assessment, its experience buffer replaced by four hand-made rollouts:
    two that see no crater at step 1 and deliver, two that see three and fail; the alternative goal
    was worth 0.6."""
    from dataclasses import replace

    from companion.predictives import ConditionedPredictions
    spec, core, world = make(predictive="conditioned", trigger="evidence")
    core.view = replace(core.view, assessment=replace(core.view.assessment, outlook=outlook))
    obs, dec = start(core, world)
    alive = np.ones((5, 4), bool)
    core.predictions = ConditionedPredictions.from_samples(
        {"craters": np.array([[0, 0, 3, 3]] * 5), "dust": np.zeros((5, 4), int)}, alive)
    core._delivered, core._alternative = np.array([1.0, 1.0, 0.0, 0.0]), 0.6
    return core, obs


def _seen(obs, craters):
    return Observation(obs.step + 1, obs.x, obs.y, craters=craters, dust=0, hits=0, in_dust=False, crater_hit=False,
                       detections=tuple(Hazard("crater", obs.x + 1.0 + i, obs.y, 1.0) for i in range(craters)))


def test_outlook_reassesses_when_the_rollouts_that_agree_with_the_view_mostly_fail():
    core, obs = _outlook_core()
    dec = core.update(_seen(obs, 3))  # predicted by half the rollouts: no surprise, but only failing ones had it
    assert dec.si["craters"] > 0.05 and dec.trigger == "outlook"


def test_outlook_stays_quiet_when_the_agreeing_rollouts_deliver_or_when_off():
    core, obs = _outlook_core()
    assert core.update(_seen(obs, 0)).assessment is None
    core, obs = _outlook_core("off")
    assert core.update(_seen(obs, 3)).assessment is None


def test_the_watching_clock_accounts_every_step_and_none_changes_nothing():
    # in flight the companion builds its core with watch_clock=None (a CPU clock is a system call mid-step):
    # the decisions must be the same as with the experiments' clock, and only the clock's run is accounted
    ticks = []

    def clock():
        ticks.append(None)
        return 0.001 * len(ticks)

    runs = {}
    for name, watch in (("clocked", clock), ("none", None)):
        spec = small_spec(strategy="etgoa")
        pol = straight_policies(spec)
        core = EtGoaCore(spec, pol, np.random.default_rng(3), "etgoa", watch)
        world = DeliveryWorld(spec, pol)
        obs, dec = start(core, world, seed=5)
        decisions, steps = [(dec.goal, dec.trigger)], 0
        while not obs.reached and steps < 60:
            obs = world.step(dec.goal)
            dec = core.update(obs)
            decisions.append((dec.goal, dec.trigger, tuple(sorted(dec.si.items()))))
            steps += 1
        runs[name] = (decisions, steps, core.watch_cpu_ms)
    (clocked, n, clocked_ms), (plain, _, plain_ms) = runs["clocked"], runs["none"]
    assert clocked == plain and n >= 5
    assert len(ticks) == 2 * n and clocked_ms == pytest.approx(n * 1.0)  # each step read the clock twice, 1 ms apart
    assert plain_ms == 0.0
