"""Feed values as the ground station's text shows them: every value one short word, never raising.

Whatever a feed sends, a value renders as a bounded string ("-" when it cannot be read, cut
with "~" past MAX_TEXT), so one hostile field costs its own cell, not the line or the
ground station. The numbers come through `etgoa.feed_values`, which bounds them. The gcs
view (`etgoa.feed_layout`) lays these out; `si_text` also explains what makes a vehicle
re-assess, which the plain numbers do not say.
"""
from __future__ import annotations

import json
import time
from typing import Any, Mapping

from etgoa.feed_values import MAX_GOALS_SHOWN, MAX_TEXT, read_epoch, read_number, read_unit

MAX_DETAIL = 240  # characters of an event's detail (JSON) rendered; wrapped, not cut, in the table


def short_text(value: Any) -> str:
    """`value` as text cut to MAX_TEXT; "-" for None."""
    if value is None:
        return "-"
    text = value if isinstance(value, str) else str(value)
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT - 1] + "~"


def cut(text: str, width: int) -> str:
    """`text` in at most `width` characters, a cut one ending in "~" so it is seen to be cut."""
    return text if len(text) <= width else text[:max(width - 1, 0)] + "~"


def number_text(value: Any, digits: int = 2) -> str:
    """A number with `digits` decimals ("-" if it is none); huge ones in 3 significant digits,
    which would otherwise push every column after them out of the table."""
    number = read_number(value)
    if number is None:
        return "-"
    return f"{number:.{digits}f}" if abs(number) < 1e9 else f"{number:.3g}"


def position_text(position: tuple | None) -> str:
    """`x,y` (floats to one decimal); "-" before any position was reported."""
    if not position:
        return "-"
    return ",".join(number_text(v, 1) if isinstance(v, float) else short_text(v) for v in position)


def clock_text(value: Any) -> str:
    """A unix time as local `HH:MM:SS`; `--:--:--` for one outside EPOCH_RANGE."""
    number = read_epoch(value)
    if number is None:
        return "--:--:--"
    try:
        return time.strftime("%H:%M:%S", time.localtime(number))
    except (OverflowError, OSError, ValueError):
        return "--:--:--"


def si_text(si: Mapping, threshold: Mapping | None = None, trigger: str = "si",
            evidence: Mapping | None = None) -> str:
    """`craters 1.000, dust 0.020`, explained: the SI is how expected the counts in view were;
    then what makes the vehicle re-assess, which depends on its trigger: under "si" an SI at or
    below its threshold delta, under "evidence" a marginal's evidence reaching 1 / delta."""
    values = ", ".join(f"{short_text(k)} {number_text(v, 3)}" for k, v in list(si.items())[:MAX_GOALS_SHOWN])
    explained = f"{values or '-'}: how expected the hazards in view were (1 = as predicted, low = surprising)"
    threshold = {short_text(k): read_number(v) for k, v in list((threshold or {}).items())[:MAX_GOALS_SHOWN]}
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
    delta = read_unit(delta)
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
    levels = ", ".join(f"{short_text(k)} {number_text(v, 1)}" for k, v in evidence.items())
    if one is not None:
        return f"evidence {levels} of {one} to re-assess"
    if None in bounds.values():  # a marginal with no threshold known: no bound to quote for it
        return f"evidence {levels}: re-assesses when one reaches 1 / its threshold"
    levels = ", ".join(f"{short_text(k)} {number_text(v, 1)} of {bounds[k]}" for k, v in evidence.items())
    return f"evidence {levels} to re-assess"


def event_text(event: Mapping, pairs: bool = False) -> str:
    """`HH:MM:SS step N kind {detail JSON}`; `pairs`: the detail as `key=value` words, which wrap."""
    detail = event.get("detail")
    detail_text = ""
    if isinstance(detail, Mapping) and detail:
        if pairs:
            words = [f"{short_text(k)}={_word(v)}" for k, v in list(detail.items())[:MAX_GOALS_SHOWN]]
            detail_text = " " + cut(" ".join(words), MAX_DETAIL)
        else:
            detail_text = " " + cut(json.dumps(detail, separators=(",", ":"), default=str), MAX_DETAIL)
    return (f"{clock_text(event.get('time'))} step {short_text(event.get('step'))} "
            f"{short_text(event.get('kind'))}{detail_text}")


def _word(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return {True: "yes", False: "no", None: "-"}[value]
    return short_text(value if isinstance(value, (str, int, float)) else json.dumps(value, default=str))
