"""The feed's payloads as typed records, and the JSON Schemas made from them (docs/feed.md).

The feed stays JSON dicts on the wire (`feed_schema` builds and bounds them); these dataclasses
say what a reader may expect in each channel, field by field, so that a recording can carry a
schema per channel (MCAP, Foxglove) without a second, hand-written copy of docs/feed.md going
stale. `json_schema(channel)` is derived from the annotations and nothing else.

The schemas are as tolerant as the feed's reading rule: extra keys are allowed everywhere and
any field may be null or missing, except the envelope (`schema`, `vehicle`, `time`) and the
few fields a channel names in `REQUIRED`, which the publisher always sets.
"""
from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any, Optional

Number = Optional[float]
Marginals = dict[str, Optional[float]]  # per monitored marginal ("craters", "dust"): SI, evidence


@dataclass
class Hazard:
    kind: Optional[str]
    x: Number
    y: Number
    r: Number


@dataclass
class Forecast:
    quantiles: list[Number]  # the levels of the two lists below, e.g. 0.1, 0.5, 0.9
    hits: list[Number]  # crater hits at the end of the rollout
    steps_to_goal: list[Number]  # steps from the assessment to the goal, of the rollouts that deliver
    rollouts: Optional[int]


@dataclass
class GoalAssessment:
    name: Optional[str]
    confidence: Number
    label: Optional[str]
    success_probability: Number  # as reported: recalibrated when the prior has a [prior.recalibration]
    raw_probability: Optional[Number]  # then the rollouts' own fraction (absent otherwise)
    outcomes: dict[str, dict[str, Any]]  # shape set by the companion
    forecast: Forecast


@dataclass
class GoalCell:
    name: Optional[str]
    x: Optional[int]
    y: Optional[int]


@dataclass
class Envelope:
    schema: int
    vehicle: str
    time: float
    seq: Optional[int]


@dataclass
class Assessment(Envelope):
    step: Optional[int]
    trigger: Optional[str]
    si: Marginals
    evidence: Marginals
    goals: list[GoalAssessment]
    chosen: Optional[str]
    goal_changed: Optional[bool]
    rollouts: Optional[int]
    compute_ms: Number


@dataclass
class Rejected:
    malformed: Optional[int]
    implausible: Optional[int]


@dataclass
class Telemetry(Envelope):
    step: Optional[int]
    x: Number
    y: Number
    lat: Number
    lon: Number
    craters: Optional[int]
    dust: Optional[int]
    hits: Optional[int]
    si: Marginals
    evidence: Marginals
    mode: Optional[str]
    armed: Optional[bool]
    mission_item: Optional[int]
    goal: Optional[str]
    confidence: Number
    seen: list[Hazard]
    rejected: Rejected


@dataclass
class Event(Envelope):
    step: Optional[int]
    kind: str
    detail: dict[str, Any]


@dataclass
class Mission(Envelope):
    name: Optional[str]
    size: list[int]
    start: list[int]
    reach_radius: Number
    cell_size_m: Number
    goals: list[GoalCell]
    fov_radius: Number
    breaking_hits: Optional[int]
    si_threshold: Marginals
    trigger: Optional[str]
    strategy: Optional[str]
    steps: Optional[int]


@dataclass
class Belief(Envelope):
    step: Optional[int]
    version: Optional[int]
    hazards: list[Hazard]


PAYLOADS = {"assessment": Assessment, "telemetry": Telemetry, "event": Event,
            "mission": Mission, "belief": Belief}
ENVELOPE_REQUIRED = ("schema", "vehicle", "time")
REQUIRED = {"event": ("kind", "detail")}  # what Feed.publish_event always sets beside the envelope
SCHEMA_NAME = "etgoa.feed.{channel}/1"
_SCALARS = {int: "integer", float: "number", str: "string", bool: "boolean"}


def _type_schema(tp: Any, nullable: bool) -> dict:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union:
        inner = [a for a in args if a is not type(None)]
        return _type_schema(inner[0], True) if len(inner) == 1 else {}
    if tp is Any:
        return {}
    if tp in _SCALARS:
        kind = _SCALARS[tp]
        return {"type": [kind, "null"] if nullable else kind}
    if origin is list:
        return {"type": ["array", "null"], "items": _type_schema(args[0], True)}
    if origin is dict:
        return {"type": ["object", "null"], "additionalProperties": _type_schema(args[1], True)}
    if dataclasses.is_dataclass(tp):
        return _object_schema(tp, ())
    raise TypeError(f"no JSON Schema for {tp!r}")


def _object_schema(cls: type, required: tuple[str, ...]) -> dict:
    hints = typing.get_type_hints(cls)
    props = {f.name: _type_schema(hints[f.name], f.name not in required) for f in dataclasses.fields(cls)}
    # a nested record may itself be null, as any field may; only the top level must be an object
    out = {"type": "object" if required else ["object", "null"], "properties": props}
    if required:
        out["required"] = list(required)
    return out


def json_schema(channel: str) -> dict:
    """The JSON Schema (draft 2020-12) of one feed channel's message."""
    cls = PAYLOADS[channel]
    schema = _object_schema(cls, ENVELOPE_REQUIRED + REQUIRED.get(channel, ()))
    schema["properties"]["schema"]["minimum"] = 1
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_NAME.format(channel=channel),
            "title": f"etgoa feed {channel}", **schema}
