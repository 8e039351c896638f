"""The zenoh feed's key names and JSON messages (docs/feed.md), with no zenoh in sight.

Keys, for a root `prefix` (default "etgoa") and a vehicle id that is one key chunk:

    <prefix>/<id>/assessment   put, each GOA
    <prefix>/<id>/telemetry    put, each step
    <prefix>/<id>/event        put, each event (kind inside the payload)
    <prefix>/<id>/status       queryable: the latest state, for late joiners
    <prefix>/<id>/alive        liveliness token, held while the feed is open

Every message is a JSON object with `"schema": 1`, `"vehicle"` and `"time"` (unix seconds);
readers must accept extra keys and missing ones. `encode` never fails: numpy scalars and
arrays become numbers and lists, NaN and infinities become null, anything else its str().
"""
from __future__ import annotations

import json
import math
import time
from typing import Any, Mapping

import numpy as np

SCHEMA = 1
DEFAULT_PREFIX = "etgoa"
CHANNELS = ("assessment", "telemetry", "event")
STATUS, ALIVE = "status", "alive"
EVENT_KINDS = ("started", "goal_changed", "delivered", "broken", "link_lost", "link_restored", "stopped",
               "advice", "proposal", "accepted", "stand_down", "resumed")  # the last five: authority (docs/vehicles.md)
TRIGGERS = ("initial", "surprise", "outlook", "exhausted", "periodic", "resume")
EVENT_FIELDS = ("schema", "vehicle", "time", "step", "kind", "detail")  # the rest goes into detail
ENCODING = "application/json"
_BAD_CHUNK = set("/*$?#")


def check_chunk(text: str, what: str = "vehicle id") -> str:
    """`text` if it can be one zenoh key chunk (no / * $ ? #, not empty), else ValueError."""
    if not isinstance(text, str) or not text or _BAD_CHUNK & set(text) or text != text.strip():
        raise ValueError(f"{what} must be a non-empty key chunk without / * $ ? # or spaces around: {text!r}")
    return text


def check_prefix(prefix: str) -> str:
    """A root prefix such as "etgoa" or "fleet/site1" (chunks without wildcards)."""
    if not isinstance(prefix, str) or not prefix.strip("/"):
        raise ValueError(f"feed prefix must be a non-empty key expression: {prefix!r}")
    for chunk in prefix.strip("/").split("/"):
        check_chunk(chunk, "feed prefix chunk")
    return prefix.strip("/")


def key(prefix: str, vehicle: str, leaf: str) -> str:
    return f"{prefix}/{vehicle}/{leaf}"


def split_key(prefix: str, key_expr: str) -> tuple[str, str] | None:
    """(vehicle, leaf) for `<prefix>/<vehicle>/<leaf...>`, None for keys outside the feed."""
    head = prefix + "/"
    if not key_expr.startswith(head):
        return None
    rest = key_expr[len(head):].split("/", 1)
    if len(rest) != 2 or not rest[0] or not rest[1]:
        return None
    return rest[0], rest[1]


# ---- building messages -------------------------------------------------------------------

def envelope(vehicle: str, payload: Mapping[str, Any] | None, now: float | None = None) -> dict:
    """`{"schema":1,"vehicle":..,"time":..}` followed by the payload's keys (its time wins)."""
    msg: dict[str, Any] = {"schema": SCHEMA, "vehicle": vehicle, "time": time.time() if now is None else now}
    if payload:
        msg.update(payload)
    msg["schema"], msg["vehicle"] = SCHEMA, vehicle
    return msg


def event_message(vehicle: str, kind: str, payload: Mapping[str, Any] | None = None,
                  now: float | None = None) -> dict:
    """An event: step (or null), kind, and detail; payload keys other than the envelope's
    (schema, vehicle, time, step, kind, detail) are merged into detail."""
    payload = dict(payload or {})
    detail = payload.pop("detail", None)
    detail = dict(detail) if isinstance(detail, Mapping) else ({} if detail is None else {"value": detail})
    for name in [k for k in payload if k not in EVENT_FIELDS]:
        detail[name] = payload.pop(name)
    msg = envelope(vehicle, payload, now)
    msg.setdefault("step", None)
    msg["kind"] = str(kind)
    msg["detail"] = detail
    return msg


def _default(obj: Any) -> Any:
    tolist = getattr(obj, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return tolist()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    if isinstance(obj, Mapping):
        return dict(obj)
    return str(obj)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def encode(msg: Mapping[str, Any]) -> str:
    """Compact JSON text of `msg`; never raises (see module doc)."""
    try:
        return json.dumps(msg, separators=(",", ":"), allow_nan=False, default=_default)
    except (ValueError, TypeError):  # NaN/inf somewhere, or keys json cannot take
        plain = json.loads(json.dumps(msg, default=_default, skipkeys=True))
        return json.dumps(_finite(plain), separators=(",", ":"), allow_nan=False)


MAX_PAYLOAD = 64 * 1024  # bytes; a feed message is a few hundred, a status reply a few KiB
MAX_INT_DIGITS = 18  # integers beyond this are not counters or steps: read as null


def _bounded_int(text: str) -> int | None:
    # a 401-digit integer is valid JSON, but float() of it overflows wherever it is used
    return int(text) if len(text.lstrip("-")) <= MAX_INT_DIGITS else None


def _finite_float(text: str) -> float | None:
    number = float(text)  # 1e999 parses as inf
    return number if math.isfinite(number) else None


def decode(data: bytes | str) -> dict | None:
    """The JSON object in `data`, or None when it is not one (other publishers, garbage).

    Hostile input is bounded here, once for every reader: more than MAX_PAYLOAD bytes is
    refused, NaN/Infinity/overflowing floats and integers of more than MAX_INT_DIGITS digits
    become None, and nesting too deep for the parser is refused rather than raised.
    """
    if len(data) > MAX_PAYLOAD:
        return None
    try:
        value = json.loads(data, parse_int=_bounded_int, parse_float=_finite_float,
                           parse_constant=lambda _name: None)
    except (ValueError, TypeError, RecursionError):  # UnicodeDecodeError is a ValueError
        return None
    return value if isinstance(value, dict) else None


# ---- the current goal, confidence and label ------------------------------------------------

def goal_entry(assessment: Mapping[str, Any] | None, name: Any) -> Mapping[str, Any] | None:
    if not assessment or name is None:
        return None
    goals = assessment.get("goals")
    if not isinstance(goals, list):
        return None
    for entry in goals:
        if isinstance(entry, Mapping) and entry.get("name") == name:
            return entry
    return None


def summary(assessment: Mapping[str, Any] | None, telemetry: Mapping[str, Any] | None) -> dict:
    """Current goal, confidence and label from the latest assessment and telemetry.

    The goal is the telemetry's `goal` when present (what the vehicle is doing now), else the
    assessment's `chosen`; confidence is the telemetry's when given, else that goal's entry in
    the assessment; the label always comes from the assessment's entry for that goal.
    """
    goal = None
    if telemetry and telemetry.get("goal") is not None:
        goal = telemetry.get("goal")
    elif assessment:
        goal = assessment.get("chosen")
    entry = goal_entry(assessment, goal)
    confidence = telemetry.get("confidence") if telemetry and telemetry.get("goal") == goal else None
    if confidence is None and entry is not None:
        confidence = entry.get("confidence")
    label = entry.get("label") if entry is not None else None
    return {"goal": goal, "confidence": _number(confidence), "label": label}


def _number(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return number if math.isfinite(number) else None


# ---- map channels: what a map view needs (docs/feed.md, "mission" and "belief") -------------
# Additive to schema 1: readers that do not know these keys never see them (they subscribe to
# what they know) or skip them (the tolerance rule), so the number stays 1.

MAP_CHANNELS = ("mission", "belief")  # puts, like the others; the latest of each is in `status`
HAZARD_KINDS = ("crater", "dust")


def hazard_list(hazards: Any) -> list[dict]:
    """`[{"kind", "x", "y", "r"}, ...]` from Hazard-like objects, dicts or (K, 4) rows
    (x, y, r, kind code 0 crater / 1 dust); rows it cannot read are left out."""
    if isinstance(hazards, np.ndarray) and hazards.dtype.kind in "fiu" and hazards.size % 4 == 0:
        # the belief map, every step it changes: one conversion, not a Python loop over numpy scalars
        rows = hazards.astype(float).reshape(-1, 4)
        rows = rows[np.isfinite(rows).all(axis=1)]
        return [{"kind": HAZARD_KINDS[int(k)] if int(k) in (0, 1) else str(int(k)), "x": x, "y": y, "r": r}
                for x, y, r, k in rows.tolist()]
    out: list[dict] = []
    for item in (hazards if hazards is not None else ()):
        try:
            if isinstance(item, Mapping):
                kind, x, y, r = item.get("kind"), item.get("x"), item.get("y"), item.get("r")
            elif hasattr(item, "kind") and hasattr(item, "x"):
                kind, x, y, r = item.kind, item.x, item.y, item.r
            else:
                x, y, r, code = (float(v) for v in item)
                kind = HAZARD_KINDS[int(code)] if int(code) in (0, 1) else str(int(code))
            entry = {"kind": str(kind), "x": float(x), "y": float(y), "r": float(r)}
        except (TypeError, ValueError, IndexError):
            continue
        if all(math.isfinite(entry[k]) for k in ("x", "y", "r")):
            out.append(entry)
    return out


def mission_payload(view: Any) -> dict:
    """The `mission` message's body from an AgentView or MissionSpec (world, goals, FOV, SI threshold):
    what a map needs and the feed did not say before. `feed.publish_mission(mission_payload(view))`."""
    world, vehicle, assessment = view.world, view.vehicle, view.assessment
    return {"name": getattr(view, "name", None),
            "size": [int(world.width), int(world.height)], "start": [int(v) for v in world.start],
            "reach_radius": float(world.reach_radius), "cell_size_m": float(world.cell_size_m),
            "goals": [{"name": g.name, "x": int(g.x), "y": int(g.y)} for g in view.goals],
            "fov_radius": float(vehicle.fov_radius), "breaking_hits": int(vehicle.breaking_hits),
            "si_threshold": {str(k): float(v) for k, v in dict(assessment.delta).items()},
            "trigger": getattr(assessment, "trigger", "si"),
            "strategy": getattr(assessment, "strategy", None), "steps": int(view.episode.steps)}


def belief_payload(step: Any, hazards: Any, version: Any = None) -> dict:
    """The `belief` message's body: the believed hazard map after the step that changed it."""
    return {"step": step, "version": version, "hazards": hazard_list(hazards)}
