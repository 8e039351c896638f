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


def si_text(si: Mapping, threshold: Mapping | None = None) -> str:
    """`craters 1.000, dust 0.020`, explained: the SI is how expected the counts in view were."""
    values = ", ".join(f"{_text(k)} {_fmt(v, 3)}" for k, v in list(si.items())[:MAX_GOALS_SHOWN])
    vals = [_num(v) for v in (threshold or {}).values()]
    g = lambda v: "-" if v is None else f"{v:g}"
    th = g(vals[0]) if vals and len(set(vals)) == 1 else ", ".join(
        f"{_text(k)} {g(v)}" for k, v in zip(threshold, vals))
    when = f"re-assesses at <= {th}" if th else "re-assesses at or below its threshold"
    return f"{values}: how expected the hazards in view were (1 = as predicted, low = surprising); {when}"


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
