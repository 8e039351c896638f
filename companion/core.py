"""The ET-GOA core: a pure state machine, `update(observation) -> decision`, with no I/O.

Algorithm 1 of the paper: at t = 0 simulate M, keep the chosen goal's per-step predicted
marginals (the experience buffer), assess and report. Then at each step t, with k steps
since the last assessment,

    si_min = min_i SI(s_{t,i}, p(s_hat_{t,i}))     over the monitored marginals (craters, dust)

and re-assess when si_i <= delta_i for some i (or, with the evidence trigger, when the evidence
against the predictive has accumulated), or when the predictions ran out (k past the rollout
horizon, or every predicted rollout had ended). With the conditioned predictive and `outlook =
"choice"` it also re-assesses when the rollouts that agree with the latest observation deliver
less often than the best alternative goal did at the last assessment:

    q + 2 sqrt(q (1 - q) / ESS) < max_{g != chosen} p_g,   q = sum_i w_i(k) y_i,  ESS = 1 / sum_i w_i(k)^2

y_i whether rollout i of the chosen goal delivered, w_i(k) the normalised conditioned weights.

An observation can be unsurprising (some rollouts predicted it) and still say the goal is now a
bad bet: a cluster opening up ahead that only the failing rollouts had. The in-process experiments
and the live companion both drive this object; the transport never sees inside it.

The core holds one of each family, each chosen once from the spec by its factory and read only
through its interface: the belief (`companion.belief`), the predictive an assessment leaves behind
(`companion.predictives`, scoring with the SI of `companion.surprise`) and the trigger
(`companion.triggers`).
"""
from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from companion import experience
from companion.belief import Belief, belief_for
from companion.goa import GoalAssessment, assess_goals, choose_goal
from companion.predictives import ConditionedPredictive, Predictive, predictive_for
from companion.rollout_kernel import compiled_path, rollouts_for
from companion.rollouts import Model
from companion.triggers import trigger_for
from mission_specs.model.agent_view import AgentView
from mission_specs.model.navigation import navigation_policies
from mission_specs.model.observation import Observation
from mission_specs.model.seeds import agent_rng
from mission_specs.recalibration import Seen, reported_probability


@dataclass(frozen=True)
class AssessmentRecord:
    step: int
    trigger: str  # initial | surprise | outlook | exhausted | periodic | resume
    si: dict  # marginal -> SI at the trigger (None when there was no prediction)
    goals: tuple[GoalAssessment, ...]
    chosen: int
    previous: int | None
    rollouts: int
    steps: int  # rollout length
    compute_ms: float  # wall time of the assessment
    evidence: dict = field(default_factory=dict)  # marginal -> evidence trigger level that fired ({} for si)
    cpu_ms: float = 0.0  # process CPU of the assessment: what it cost, whatever else the machine ran

    @property
    def chosen_assessment(self) -> GoalAssessment:
        return next(g for g in self.goals if g.goal == self.chosen)


@dataclass(frozen=True)
class Decision:
    step: int
    goal: int
    changed: bool  # the goal differs from the one before this decision
    si: dict  # marginal -> SI of this observation (None without a prediction)
    assessment: AssessmentRecord | None = None

    @property
    def trigger(self) -> str | None:
        return self.assessment.trigger if self.assessment else None


@dataclass
class EtGoaCore:
    """One agent's ET-GOA state. `strategy` is random | goa | etgoa | periodic."""

    view: AgentView  # the agent's view of the mission: never the truth
    policies: np.ndarray
    rng: np.random.Generator
    strategy: str | None = None
    # the CPU clock that accounts the watching between assessments (watch_cpu_ms), for the compute frontier; None
    # in flight: a CPU clock is a system call, and under load the scheduler takes the core there, mid-step
    watch_clock: Callable[[], float] | None = time.process_time
    model: Model = field(init=False)

    def __post_init__(self):
        a = self.view.assessment
        self.strategy = self.strategy or a.strategy
        self.model = Model.for_spec(self.view, self.policies)
        self.names = list(self.view.goal_table.names)
        self.delta = dict(a.delta)
        # compiled or numpy: the same rule and distributions (tests/companion/test_rollout_kernel.py); the
        # watching between assessments the same floats (tests/companion/test_watch_kernel.py)
        self.model.compiled = compiled_path()
        # each family chosen once, from the spec; past here nothing asks which kind it holds
        self.new_belief = belief_for(self.view, self.model)
        self.new_predictive = predictive_for(a, self.model.compiled)
        self.trigger = trigger_for(a)
        self.simulate = rollouts_for(self.model.compiled)

    # -- life cycle
    def reset(self, obs: Observation, known_hazards: np.ndarray, trigger: str = "initial",
              goal: int | None = None) -> Decision:
        """Start (or resume, mid-episode) from an observation and the a-priori map."""
        self.belief: Belief = self.new_belief(known_hazards)
        self.last_obs = obs
        self.goal = goal
        self.origin: tuple[int, int] | None = None  # where the current goal's straight-line leg starts
        self.predictions: Predictive | None = None
        self._conditioned = False  # whether `predictions` absorbs steps (a Protocol isinstance is slow per step)
        self.t_assess = obs.step
        self.history: list[AssessmentRecord] = []
        # process CPU of watching for a trigger (SIs, the trigger, the outlook, absorbing the step):
        # with the assessments' cpu_ms, what deciding when to re-assess costs (the compute frontier)
        self.watch_cpu_ms = 0.0
        self.dust_seen = bool(obs.in_dust)  # a cell of the reported probability's recalibration
        self.belief.update(obs.x, obs.y, obs.detections, self._blind(obs), obs.step)
        if self.strategy == "random":
            previous = self.goal
            self.goal = int(self.rng.integers(len(self.view.goals)))
            return Decision(obs.step, self.goal, previous is not None and previous != self.goal, self._no_si())
        rec = self._assess(obs, trigger, self._no_si())
        return Decision(obs.step, self.goal, rec.previous is not None and rec.previous != rec.chosen, rec.si, rec)

    def update(self, obs: Observation) -> Decision:
        """One observation in, one decision out."""
        self._learn_motion(obs)
        self.dust_seen = self.dust_seen or bool(obs.in_dust)
        self.belief.update(obs.x, obs.y, obs.detections, self._blind(obs), obs.step)
        if self.strategy == "random":
            return Decision(obs.step, self.goal, False, self._no_si())
        clock = self.watch_clock
        if clock is None:
            si, trigger = self._watch(obs)
        else:
            c0 = clock()
            si, trigger = self._watch(obs)
            self.watch_cpu_ms += (clock() - c0) * 1e3
        if trigger is None:
            return Decision(obs.step, self.goal, False, si)
        rec = self._assess(obs, trigger, si)
        return Decision(obs.step, self.goal, rec.previous != rec.chosen, si, rec)

    def _watch(self, obs: Observation) -> tuple[dict, str | None]:
        """This step's SIs and what they (or the outlook, or the clock) say: the trigger to re-assess
        for, or None. A step that triggers nothing is absorbed into a conditioned predictive."""
        si = self.surprise(obs)
        k = obs.step - self.t_assess
        trigger = None
        if self.strategy == "etgoa":
            if any(v is None for v in si.values()):
                trigger = "exhausted"
            elif self.trigger.fires(si):
                trigger = "surprise"
        elif self.strategy == "periodic" and k >= self.view.assessment.period:
            trigger = "periodic"
        if trigger is None and self._steps_left(obs.step) > 0:
            if self._conditioned:  # its next prediction weighs this step in
                self.predictions.absorb(k, {m: getattr(obs, m) for m in self.delta})
            if self.strategy == "etgoa" and self._outlook_fell(k):
                trigger = "outlook"
        return si, trigger

    # -- pieces
    def _learn_motion(self, obs: Observation) -> None:
        """Count the last step's slip: the cell the goal's policy commanded against the cell reached."""
        prev, self.last_obs = self.last_obs, obs
        motion = self.belief.motion
        if motion is None or self.goal is None or obs.step != prev.step + 1:
            return
        if self.view.vehicle.dust_position_noise_m > 0 and (prev.in_dust or obs.in_dust):
            return  # a position in dust is an estimate: an apparent slip may be the sensor's scatter
        grid = self.model.grid
        start = grid.cell(prev.x, prev.y)
        commanded = int(self.model.next_cell[start, self.model.policies[self.goal, start]])
        motion.observe(commanded, start, grid.cell(obs.x, obs.y), prev.in_dust)

    @property
    def map_contradicted(self) -> bool:
        """Whether what the sensor reported has contradicted the a-priori map so far."""
        return self.belief.out_of_date

    def seen(self, step: int) -> Seen:
        """What the agent has seen by `step`: the cell of its reported probability's recalibration and the
        calibration report's subgroups (None for what a belief keeps no account of)."""
        mb = getattr(self.belief, "map_belief", None)
        if mb is None:
            return Seen(None, None, self.dust_seen, step)
        return Seen(bool(len(mb.refuted_ids)) or mb.vanished > 0,
                    any(bool(v.any()) for v in mb.unmapped_seen.values()), self.dust_seen, step)

    def _outlook_fell(self, k: int) -> bool:
        """Whether the last assessment's rollouts that agree with what the vehicle sees now say its goal
        has become worse than the best alternative was worth then: the choice may no longer hold."""
        if self.view.assessment.outlook != "choice" or self._alternative is None:
            return False
        p = self.predictions
        if not self._conditioned or not p.covers(k + 1):
            return False
        total, now, sum_sq = p.outlook_terms(self._delivered)  # the compiled class: one pass, the same floats
        if total <= 0.0:
            return False
        # a claim about the choice needs the agreeing rollouts to carry it: two standard errors of the
        # weighted mean, by its effective sample size (late in an episode few rollouts still run)
        ess = 1.0 / sum_sq
        return now + 2.0 * math.sqrt(max(now * (1.0 - now), 0.0) / ess) < self._alternative

    def _blind(self, obs: Observation) -> bool:
        """Whether the model says this step's sensor may have missed hazards (in dust)."""
        return obs.in_dust and self.view.vehicle.dust_miss > 0

    def _no_si(self) -> dict:
        return {m: None for m in self.delta}

    def surprise(self, obs: Observation) -> dict:
        """SI of each monitored marginal against the experience buffer (None: no prediction)."""
        k = obs.step - self.t_assess
        p = self.predictions
        if p is None or not p.covers(k):
            return self._no_si()
        return {m: p.surprise(k, m, getattr(obs, m)) for m in self.delta}  # marginals are Observation fields

    def _steps_left(self, t: int) -> int:
        e = self.view.episode
        return max(e.delivery_budget - t, e.steps - t)

    def ask(self, obs: Observation, trigger: str = "asked") -> AssessmentRecord:
        """What the agent would answer if asked now, leaving this core exactly as it was: the question
        is put to a copy whose changing parts are its own (the generator, the model the belief loads
        into, the trigger's accumulated evidence, the history), so asking cannot steer the mission."""
        asked = copy.copy(self)
        asked.rng = copy.deepcopy(self.rng)
        asked.model = copy.copy(self.model)
        asked.trigger = copy.deepcopy(self.trigger)
        asked.history = list(self.history)
        return asked.assess_now(obs, trigger)

    def assess_now(self, obs: Observation, trigger: str) -> AssessmentRecord:
        """Assess at this observation whatever the trigger says, with no SI behind it (a question from
        outside the mission: the in-mission calibration asks it, the benchmark times it). Like any
        assessment it re-targets the core and starts a new experience buffer."""
        return self._assess(obs, trigger, self._no_si())

    def _assess(self, obs: Observation, trigger: str, si: dict) -> AssessmentRecord:
        a = self.view.assessment
        t0, c0 = time.perf_counter(), time.process_time()
        self.belief.load(self.model, self.rng)
        steps = max(1, min(a.horizon, self._steps_left(obs.step)))
        budget = self.view.episode.delivery_budget - obs.step
        cell = self.model.grid.cell(obs.x, obs.y)
        goals = np.arange(len(self.view.goals))
        here = tuple(int(v) for v in self.model.grid.xy(cell))
        if self.view.vehicle.navigation != "policy":
            # the goal driven keeps its leg; any other would start one here, as the autopilot does
            origins = [self.origin if g == self.goal and self.origin is not None else here for g in goals]
            self.model.policies = navigation_policies(self.model.grid, self.view.goal_table.xy, origins,
                                                      self.policies, self.view.vehicle.navigation)
        ro = self.simulate(self.model, cell, obs.hits, goals, a.rollouts, steps, budget, self.rng)
        results = assess_goals(ro, self.names, a.outcomes, a.mapping, self.model.breaking_hits, self.model.compiled)
        chosen = choose_goal(results, self.view.goal_table.xy, obs.x, obs.y)
        recal = self.view.belief.recalibration
        if recal is not None:  # what is reported; the choice above and the outlook below read the raw fractions
            seen = self.seen(obs.step)
            results = [replace(g, success_probability=reported_probability(recal, g.success_probability, seen),
                               raw_probability=g.success_probability) for g in results]
        # experience buffer: the chosen goal's predicted FOV counts, step by step, while each rollout runs
        cols = ro.columns(chosen)
        tables = self.model.tables if self.model.sampled is None else self.model.sampled
        rows = experience.rows_for(ro, chosen, tables, steps, self.model.breaking_hits, self.model.compiled)
        q = self.view.vehicle.dust_miss
        if q > 0:  # in dust each hazard in view is reported with probability 1 - q, in the model as in the truth
            samples, alive = rows.whole()
            P = ro.path[:, cols] if ro.map_offset is None else ro.path[:, cols] + ro.map_offset[cols]
            keep = np.where(tables.in_dust[P], 1.0 - q, 1.0)
            rows = experience.ArrayRows({m: self.rng.binomial(v, keep) for m, v in samples.items()}, alive)
        self.predictions = self.new_predictive(rows)
        self._conditioned = _conditioned(self.predictions)
        self._delivered = ro.delivered[cols].astype(float)
        others = [g.rollout_probability for g in results if g.goal != chosen]
        self._alternative = max(others) if others else None
        ms, cpu_ms = (time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3
        rec = AssessmentRecord(obs.step, trigger, dict(si), tuple(results), chosen, self.goal, a.rollouts, steps, ms,
                               self.trigger.levels() if trigger == "surprise" else {}, cpu_ms)
        if chosen != self.goal or self.origin is None:
            self.origin = here
        self.goal = chosen
        self.t_assess = obs.step
        self.trigger.reset()
        self.history.append(rec)
        return rec


_CONDITIONED: dict[type, bool] = {}


def _conditioned(predictive) -> bool:
    """isinstance against the Protocol once per class of predictive: the check walks the protocol's members
    (~50 us an assessment); a class's instances all have the same ones."""
    kind = type(predictive)
    if kind not in _CONDITIONED:
        _CONDITIONED[kind] = isinstance(predictive, ConditionedPredictive)
    return _CONDITIONED[kind]


def new_core(view: AgentView, policies, strategy: str | None, agent_seed: int,
             watch_clock: Callable[[], float] | None = time.process_time) -> EtGoaCore:
    """The core whose draws come from `agent_seed`, in the agent's own stream domain (no truth stream).

    The experiments and the companion pass the episode's number, so a strategy meets the same
    draws in-process and over MAVLink; that number keys nothing of the truth in the agent's domain.
    """
    return EtGoaCore(view, policies, agent_rng(agent_seed), strategy, watch_clock)
