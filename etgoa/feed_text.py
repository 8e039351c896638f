"""Values as the ground station's text shows them: bounded, hostile-safe formatting of feed fields.

Every feed value is hostile until checked (docs/feed.md "Security"): numbers are read with
bounds (confidence in [0, 1], times within EPOCH_RANGE), text is cut to MAX_TEXT, and nothing
here raises on a wrong type. `etgoa.feed_view` lays these out; the dashboard and the gcs reuse them.
"""
from __future__ import annotations

import json
import math
import time
from typing import Any, Mapping

MAX_TEXT = 48  # characters of any one value rendered
MAX_GOALS_SHOWN = 12
MAX_DETAIL = 240  # characters of an event's detail (JSON) rendered; wrapped, not cut, in the table
EPOCH_RANGE = (0.0, 4102444800.0)  # event times outside 1970..2100 are unknown ("--:--:--")


def _word(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return {True: "yes", False: "no", None: "-"}[value]
    return _text(value if isinstance(value, (str, int, float)) else json.dumps(value, default=str))


def _cut(text: str, width: int) -> str:
    return text if len(text) <= width else text[:max(width - 1, 0)] + "~"


def si_text(si: Mapping, threshold: Mapping | None = None, trigger: str = "si",
            evidence: Mapping | None = None) -> str:
    """`craters 1.000, dust 0.020`, explained: the SI is how expected the counts in view were;
    then what makes the vehicle re-assess, which depends on its trigger: under "si" an SI at or
    below its threshold delta, under "evidence" a marginal's evidence reaching 1 / delta."""
    values = ", ".join(f"{_text(k)} {_fmt(v, 3)}" for k, v in list(si.items())[:MAX_GOALS_SHOWN])
    explained = f"{values or '-'}: how expected the hazards in view were (1 = as predicted, low = surprising)"
    threshold = {_text(k): _num(v) for k, v in list((threshold or {}).items())[:MAX_GOALS_SHOWN]}
    if trigger == "evidence":
        return f"{explained}; {_evidence_when(threshold, evidence or {})}"
    vals = list(threshold.values())
    th = _g(vals[0]) if vals and len(set(vals)) == 1 else ", ".join(f"{k} {_g(v)}" for k, v in threshold.items())
    when = f"re-assesses at <= {th}" if th else "re-assesses at or below its threshold"
    return f"{explained}; {when}"


def _g(value: float | None) -> str:
    return "-" if value is None else f"{value:g}"


def _bound(delta: Any) -> str | None:
    """1 / delta, the evidence at which a marginal re-assesses; None when delta is unknown."""
    delta = _unit(delta)
    if delta is None:
        return None
    return "inf" if delta == 0.0 else f"{1.0 / delta:g}"  # delta 0: no evidence is enough


def _evidence_when(threshold: Mapping, evidence: Mapping) -> str:
    """`evidence craters 1.0, dust 3.2 of 20 to re-assess`; one bound when the marginals share it."""
    fallback = threshold.get("all")  # `etgoa gcs --si-threshold 0.05` names no marginal
    names = list(evidence) or list(threshold)
    bounds = {k: _bound(threshold.get(k, fallback)) for k in names}
    shared = set(bounds.values())
    one = shared.pop() if len(shared) == 1 else None
    if not evidence:
        return f"re-assesses when the evidence against the prediction reaches {one or '1 / its threshold'}"
    levels = ", ".join(f"{_text(k)} {_fmt(v, 1)}" for k, v in evidence.items())
    if one is not None:
        return f"evidence {levels} of {one} to re-assess"
    if None in bounds.values():  # a marginal with no threshold known: no bound to quote for it
        return f"evidence {levels}: re-assesses when one reaches 1 / its threshold"
    levels = ", ".join(f"{_text(k)} {_fmt(v, 1)} of {bounds[k]}" for k, v in evidence.items())
    return f"evidence {levels} to re-assess"


def read_trigger(value: Any) -> str:
    """The mission's `trigger`: "evidence", else "si" (old companions send none, the paper's rule)."""
    return "evidence" if isinstance(value, str) and value == "evidence" else "si"


def evidence_levels(value: Any) -> dict:
    """The telemetry's `evidence`, bounded like the SI threshold: at most MAX_GOALS_SHOWN marginals,
    names cut to MAX_TEXT, each level a finite number >= 0 or None (JSON's null for an infinite
    level, or whatever else was sent); {} when it is not an object."""
    if not isinstance(value, Mapping):
        return {}
    return {str(k)[:MAX_TEXT]: _level(v) for k, v in list(value.items())[:MAX_GOALS_SHOWN]}


def event_text(event: Mapping, pairs: bool = False) -> str:
    """`HH:MM:SS step N kind {detail JSON}`; `pairs`: the detail as `key=value` words, which wrap."""
    detail = event.get("detail")
    detail_text = ""
    if isinstance(detail, Mapping) and detail:
        if pairs:
            words = [f"{_text(k)}={_word(v)}" for k, v in list(detail.items())[:MAX_GOALS_SHOWN]]
            detail_text = " " + _cut(" ".join(words), MAX_DETAIL)
        else:
            detail_text = " " + _cut(json.dumps(detail, separators=(",", ":"), default=str), MAX_DETAIL)
    return f"{_clock(event.get('time'))} step {_text(event.get('step'))} {_text(event.get('kind'))}{detail_text}"


def _pos(position: tuple | None) -> str:
    if not position:
        return "-"
    return ",".join(_fmt(v, 1) if isinstance(v, float) else _text(v) for v in position)


def _num(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: float() of a huge integer
        return None
    return number if math.isfinite(number) else None


def _unit(value: Any) -> float | None:
    """A confidence: a number in [0, 1], else None."""
    number = _num(value)
    return number if number is not None and 0.0 <= number <= 1.0 else None


def _level(value: Any) -> float | None:
    """An evidence level: a finite number >= 0 (a product of e-values), else None. Only a number:
    the companion sends nothing else, so "3.2" is not read as one."""
    number = _num(value) if isinstance(value, (int, float)) else None
    return number if number is not None and number >= 0.0 else None


def _epoch(value: Any) -> float | None:
    """A unix time within EPOCH_RANGE, else None (time.localtime dies on 1e300 and -1e18)."""
    number = _num(value)
    return number if number is not None and EPOCH_RANGE[0] <= number <= EPOCH_RANGE[1] else None


def _fmt(value: Any, digits: int = 2) -> str:
    number = _num(value)
    if number is None:
        return "-"
    return f"{number:.{digits}f}" if abs(number) < 1e9 else f"{number:.3g}"


def _text(value: Any) -> str:
    if value is None:
        return "-"
    text = value if isinstance(value, str) else str(value)
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT - 1] + "~"


def _clock(value: Any) -> str:
    number = _epoch(value)
    if number is None:
        return "--:--:--"
    try:
        return time.strftime("%H:%M:%S", time.localtime(number))
    except (OverflowError, OSError, ValueError):
        return "--:--:--"
