"""From an episode's assessment records to what the figures and tests read.

The confidence an agent reports holds from one assessment to the next, so the per-step
trace is a step function; after the episode ended (delivered or broken) there is none.
"""
from __future__ import annotations

from typing import Sequence

ORDINALS = ("first", "second", "third", "fourth", "fifth")


def point_names(n_events: int) -> list[str]:
    return ["initial"] + [f"after_{ORDINALS[k] if k < len(ORDINALS) else k + 1}" for k in range(n_events)]


def event_steps(spec) -> list[int]:
    """Distinct steps at which the spec's events fire, in order."""
    return sorted({int(e.step) for e in spec.events})


def confidence_trace(records: Sequence[dict], end_step: int, length: int) -> list[float | None]:
    """Reported confidence at steps 0..length-1: the last assessment's value, None past end_step."""
    out: list[float | None] = [None] * length
    recs = sorted(records, key=lambda r: r["step"])
    j, current = 0, None
    for t in range(min(length, end_step + 1)):
        while j < len(recs) and recs[j]["step"] <= t:
            current = recs[j]["confidence"]
            j += 1
        out[t] = current
    return out


def first_in_window(records: Sequence[dict], lo: int, hi: int | None) -> dict | None:
    """The first assessment with lo <= step < hi (hi None: no upper bound)."""
    for r in sorted(records, key=lambda r: r["step"]):
        if r["step"] >= lo and (hi is None or r["step"] < hi):
            return r
    return None


def event_points(records: Sequence[dict], events: Sequence[int]) -> dict[str, dict | None]:
    """The initial assessment and the first assessment after each event.

    "After event k" is the first assessment at or after its step and before the next
    event's step: a later one answers the next event, not this one. None when there is
    none (for example the rover broke before the event).
    """
    names = point_names(len(events))
    out = {names[0]: first_in_window(records, 0, 1)}
    for k, step in enumerate(events):
        nxt = events[k + 1] if k + 1 < len(events) else None
        out[names[k + 1]] = first_in_window(records, step, nxt)
    return out
