"""What a mission is: the shipped specs, the code that reads them, and the model of the world they describe.

The ground floor of the project (docs/architecture.md): both the vehicle (`sitl_sim`) and the agent
(`companion`) stand on it, and it imports nothing of ours.

    *.toml                  the shipped specs, package data, found by name (`etgoa run demo`)
    schema                  dataclasses whose field metadata declare each TOML field once, the choice
                            lists and the resource limits
    positions               the TOML line scanner (a problem names its line)
    read, sections,         the reader: every problem names the file, the line, the field path and
    read_hazards            what is wrong (`SpecError.problems`, one line each)
    parse, load             text -> spec (with limits), files -> spec
    model/                  the mission model: grid frame, goals and the reach rule, hazards, the batch
                            transition kernel, observations, seeds, policies, the agent's view

The format is documented in docs/spec-format.md.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from mission_specs.load import load_spec, load_spec_or_report
from mission_specs.parse import parse_spec
from mission_specs.positions import key_lines
from mission_specs.schema import (
    EVENT_ACTIONS,
    EXPERIMENTS,
    GENERATORS,
    HAZARD_KINDS,
    MAPPINGS,
    MARGINALS,
    MAX_GENERATED,
    OUTCOMES,
    SI_METHODS,
    STRATEGIES,
    BELIEFS,
    NAVIGATIONS,
    MOTION_MODELS,
    PREDICTIVES,
    TRIGGERS,
    Assessment,
    Belief,
    Episode,
    Event,
    Experiment,
    Generator,
    Goal,
    Hazard,
    HazardSet,
    MissionSpec,
    Outcome,
    Policy,
    SpecError,
    Spawn,
    Vehicle,
    World,
)


def shipped() -> dict[str, Path]:
    """Name -> path of every shipped spec."""
    root = resources.files(__name__)
    return {p.name[:-5]: Path(str(p)) for p in root.iterdir() if p.name.endswith(".toml")}


def resolve(name_or_path: str | Path) -> Path:
    """A path as given if it exists (or looks like a path), else the shipped spec of that name."""
    p = Path(name_or_path)
    if p.exists() or p.suffix or len(p.parts) > 1:
        return p
    return shipped().get(str(name_or_path), p)


__all__ = [
    "BELIEFS", "Belief", "NAVIGATIONS", "EVENT_ACTIONS", "EXPERIMENTS", "MOTION_MODELS", "PREDICTIVES", "TRIGGERS", "GENERATORS", "HAZARD_KINDS", "MAPPINGS", "MARGINALS", "MAX_GENERATED", "OUTCOMES",
    "SI_METHODS", "STRATEGIES", "Assessment", "Episode", "Event", "Experiment", "Generator", "Goal", "Hazard",
    "HazardSet", "MissionSpec", "Outcome", "Policy", "SpecError", "Spawn", "Vehicle", "World", "key_lines", "load_spec",
    "load_spec_or_report", "parse_spec", "resolve", "shipped",
]
