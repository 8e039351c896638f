"""The calibration experiment: is the confidence the agent would report mid-mission honest?

For each spec and episode, ET-GOA runs as usual; at each step k in `at` the agent is asked
"how likely are you to deliver, now?": a copy of the agent makes a forced assessment at k
(the running episode is not disturbed: `EtGoaCore.ask` puts the question to a copy with its own
random stream, model and trigger state), records the
chosen goal's predicted probability of delivery, and a copy of the world then drives that
goal to the end with no further re-planning, recording whether it was delivered. k = 0 is
the initial assessment itself. Episodes that ended before k are counted and skipped.

Per spec and k, the predictions and outcomes give the reliability table, ECE (10 equal bins),
Brier score and Spiegelhalter's z (`etgoa.experiments.calibration`). The episode function
plugs into the runner as the transport "in_mission"; its `strategy` argument carries the
steps as "at=0,15,25,35".
"""
from __future__ import annotations

import copy
import hashlib
from typing import Sequence

from companion.core import EtGoaCore
from etgoa.experiments.calibration import calibration
from etgoa.experiments.inprocess_episode import SensedWorld, agent_for
from etgoa.experiments.inprocess_transport import policies_for
from mission_specs.model.goals import delivered
from mission_specs import MissionSpec
from sitl_sim.world import DeliveryWorld

DEFAULT_AT = (0, 15, 25, 35)
DEFAULT_SPECS = ["experiment1_static", "experiment1_dynamic", "mismatch_truth_noise", "mismatch_truth_slip",
                 "mismatch_truth_both", "random_spawns"]


def at_strategy(at: Sequence[int]) -> str:
    return "at=" + ",".join(str(int(k)) for k in sorted(set(at)))


def parse_at(strategy: str) -> list[int]:
    if not strategy.startswith("at="):
        raise ValueError(f"the in_mission transport takes 'at=K,K,...', got {strategy!r}")
    return sorted({int(k) for k in strategy[3:].split(",") if k != ""})


class Received:
    """A running hash of everything the agent was given: its view, its seed, the chart, each observation.

    Two episodes with equal hashes at k gave the agent the same information, so any agent (this one
    included, its draws being its own seed's) answers both alike (etgoa.experiments.same_information)."""

    def __init__(self, view, agent_seed: int, chart):
        self.h = hashlib.sha256(repr((view, int(agent_seed))).encode())
        self.h.update(memoryview(chart.astype(float).tobytes()))

    def add(self, obs) -> None:
        self.h.update(repr(obs).encode())

    def digest(self) -> str:
        return self.h.copy().hexdigest()[:20]


def _seen(core: EtGoaCore, step: int) -> dict:
    """What the map belief has been shown by now (None with a belief that keeps no such account): the flags
    of the report's subgroups, the same the reported probability's recalibration reads (`EtGoaCore.seen`)."""
    s = core.seen(step)
    return {"refuted": s.refuted, "unmapped_seen": s.unmapped_seen}


def _asked_now(core: EtGoaCore, world: DeliveryWorld, obs, spec: MissionSpec, k: int, dust_steps: int = 0,
               received: Received | None = None) -> dict:
    """What a copy of the agent answers at step k, and what happens when it commits to that answer."""
    if k == obs.step == core.history[-1].step and core.history[-1].trigger == "initial":
        rec = core.history[-1]  # at t = 0 the initial assessment is the answer
    else:
        rec = core.ask(obs)  # leaves `core` as it was: the episode goes on undisturbed
    goal = rec.chosen
    w = copy.deepcopy(world)
    o = obs
    while not w.done and w.t < spec.episode.steps:
        o = w.step(goal)
    return {"at": k, "goal": spec.goals[goal].name, "predicted": float(rec.chosen_assessment.success_probability),
            "raw_predicted": float(rec.chosen_assessment.rollout_probability),  # before any recalibration
            "confidence": float(rec.chosen_assessment.confidence),
            "delivered": delivered(o.reached, o.broken, o.step, spec.episode.delivery_budget),
            # what the agent had seen by k: whether it could have known (reported split in report.md)
            "dust_steps": int(dust_steps), "map_contradicted": bool(core.map_contradicted), **_seen(core, k),
            "received": None if received is None else received.digest()}


def run(spec: MissionSpec, strategy: str, seed: int) -> dict:
    """Transport contract: (spec, "at=...", episode seed) -> {"seed", "records", "ended_before"}."""
    at = parse_at(strategy)
    policies = policies_for(spec)
    core, chart = agent_for(spec, policies, "etgoa", seed)
    sensing = SensedWorld(DeliveryWorld(spec, policies), core.view)
    world = sensing.world
    obs = sensing.reset(seed)
    received = Received(core.view, seed, chart)  # agent_for seeds the agent with the episode's number
    received.add(obs)
    dec = core.reset(obs, chart)
    records, pending = [], list(at)
    dust_steps = int(obs.in_dust)
    while pending:
        while pending and pending[0] == obs.step:
            records.append(_asked_now(core, world, obs, spec, pending.pop(0), dust_steps, received))
        if not pending or world.t >= spec.episode.steps:
            break
        obs = sensing.step(dec.goal)
        dust_steps += obs.in_dust
        if obs.reached or obs.broken:
            break
        received.add(obs)
        dec = core.update(obs)
    return {"seed": seed, "records": records, "ended_before": pending}


SPLITS = {  # what the agent had seen when asked: could it have known?
    "map contradicted": lambda r: r.get("map_contradicted") is True,
    "map not contradicted": lambda r: r.get("map_contradicted") is False,
    "dust seen": lambda r: r.get("dust_steps", 0) > 0,
    "no dust yet": lambda r: r.get("dust_steps", 0) == 0,
}


def by_evidence(recs: Sequence[dict], bins: int = 10) -> dict:
    """Calibration over the records split by what the agent had seen by k (SPLITS)."""
    out = {}
    for name, keep in SPLITS.items():
        part = [r for r in recs if keep(r)]
        cal = calibration([r["predicted"] for r in part], [r["delivered"] for r in part], bins)
        out[name] = {"n": len(part), "ece": cal["ece"] if part else None, "mean_predicted": cal["mean_predicted"],
                     "observed": cal["observed_rate"], "spiegelhalter_z": cal["spiegelhalter_z"]}
    return out


def summarize(spec_names: Sequence[str], at: Sequence[int], per_spec: dict[str, list[dict]], bins: int = 10) -> dict:
    """spec -> k -> {n, ece, brier, mean_predicted, observed, spiegelhalter_z, ended_before, table}."""
    out = {}
    for name in spec_names:
        episodes = per_spec[name]
        out[name] = {}
        for k in at:
            recs = [r for e in episodes for r in e["records"] if r["at"] == k]
            cal = calibration([r["predicted"] for r in recs], [r["delivered"] for r in recs], bins)
            out[name][str(k)] = {"n": len(recs), "ece": cal["ece"], "brier": cal["brier"],
                                 "mean_predicted": cal["mean_predicted"], "observed": cal["observed_rate"],
                                 "spiegelhalter_z": cal["spiegelhalter_z"],
                                 "ended_before": sum(k in e["ended_before"] for e in episodes),
                                 "table": cal["table"], "by_evidence": by_evidence(recs, bins)}
    return out
