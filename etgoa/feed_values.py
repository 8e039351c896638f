"""Feed values read as what they claim to be: bounded, and None instead of an exception.

Every feed value is hostile until checked (docs/feed.md "Security"): a ground station that
raised on a string where a number belongs, or kept a thousand-entry mapping, could be stopped
or swamped by anyone who can publish. So numbers are read with bounds (confidence in [0, 1],
times within EPOCH_RANGE), names are cut to MAX_TEXT, mappings to MAX_GOALS_SHOWN entries,
and nothing here raises on a wrong type. The views fold with these (`etgoa.feed_view`, the
dashboard's `Fleet`); `etgoa.feed_text` formats what they read.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

MAX_TEXT = 48  # characters of any one value kept or rendered
MAX_GOALS_SHOWN = 12  # entries of any one per-goal or per-marginal mapping
EPOCH_RANGE = (0.0, 4102444800.0)  # event times outside 1970..2100 are unknown


def read_number(value: Any) -> float | None:
    """A finite number (bool is not one, though Python says so), else None."""
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: float() of a huge integer
        return None
    return number if math.isfinite(number) else None


def read_unit(value: Any) -> float | None:
    """A confidence: a number in [0, 1], else None."""
    number = read_number(value)
    return number if number is not None and 0.0 <= number <= 1.0 else None


def read_epoch(value: Any) -> float | None:
    """A unix time within EPOCH_RANGE, else None (time.localtime dies on 1e300 and -1e18)."""
    number = read_number(value)
    return number if number is not None and EPOCH_RANGE[0] <= number <= EPOCH_RANGE[1] else None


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


def _level(value: Any) -> float | None:
    """An evidence level: a finite number >= 0 (a product of e-values), else None. Only a number:
    the companion sends nothing else, so "3.2" is not read as one."""
    number = read_number(value) if isinstance(value, (int, float)) else None
    return number if number is not None and number >= 0.0 else None
