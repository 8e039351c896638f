"""The in-process transport: one episode by direct calls, returned as a plain episode record.

Every transport returns the same record, so the experiments never know how an episode ran:

    seed, strategy, delivered, broken, steps, hits, goal, assessments (count), trigger_steps,
    compute_ms (sum over the episode), initial_success_probability (chosen goal at t = 0),
    records: one dict per assessment, in order:
        step, trigger, goal (chosen name), confidence (chosen goal's delivery GOA),
        success_probability (chosen goal's), compute_ms
"""
from __future__ import annotations

from etgoa.experiments.inprocess_episode import EpisodeResult, run_episode
from mission_specs.model.policies import spec_policies
from mission_specs import MissionSpec

_POLICIES: dict[str, object] = {}


def policies_for(spec: MissionSpec):
    """The spec's goal policies, kept per process (they depend only on world, goals and policy)."""
    key = repr((spec.world, spec.goals, spec.policy))
    if key not in _POLICIES:
        _POLICIES[key] = spec_policies(spec)
    return _POLICIES[key]


def assessment_records(history, spec: MissionSpec) -> list[dict]:
    """One plain dict per AssessmentRecord, in order (the record's `records`)."""
    return [{"step": a.step, "trigger": a.trigger, "goal": spec.goals[a.chosen].name,
             "confidence": float(a.chosen_assessment.confidence),
             "success_probability": float(a.chosen_assessment.success_probability),
             "compute_ms": round(float(a.compute_ms), 3)}
            for a in history]


def episode_record(result: EpisodeResult, spec: MissionSpec) -> dict:
    rec = result.summary()
    rec["records"] = assessment_records(result.assessments, spec)
    return rec


def run(spec: MissionSpec, strategy: str, seed: int) -> dict:
    """Transport contract: (spec, strategy, episode seed) -> episode record."""
    return episode_record(run_episode(spec, policies_for(spec), strategy, seed), spec)
