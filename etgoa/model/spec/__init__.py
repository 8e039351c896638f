"""Mission specs: the schema, and loading a TOML spec into it or reporting every problem.

A problem names the file, the line, the field path and what is wrong (`SpecError.problems`,
one line each). The package: `schema` (dataclasses whose field metadata declare each TOML
field once, the choice lists and the resource limits), `positions` (the TOML line scanner),
`read`/`sections`/`read_hazards` (the reader), `parse` (text -> spec, limits), `load` (files).
The format is documented in docs/spec-format.md.
"""
from etgoa.model.spec.load import load_spec, load_spec_or_report
from etgoa.model.spec.parse import parse_spec
from etgoa.model.spec.positions import key_lines
from etgoa.model.spec.schema import (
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

__all__ = [
    "BELIEFS", "Belief", "EVENT_ACTIONS", "EXPERIMENTS", "MOTION_MODELS", "PREDICTIVES", "TRIGGERS", "GENERATORS", "HAZARD_KINDS", "MAPPINGS", "MARGINALS", "MAX_GENERATED", "OUTCOMES",
    "SI_METHODS", "STRATEGIES", "Assessment", "Episode", "Event", "Experiment", "Generator", "Goal", "Hazard",
    "HazardSet", "MissionSpec", "Outcome", "Policy", "SpecError", "Spawn", "Vehicle", "World", "key_lines", "load_spec",
    "load_spec_or_report", "parse_spec",
]
