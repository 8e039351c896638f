"""The ground station's view laid out as text: plain lines for a log, a fitted table for a terminal.

`FleetView.lines()` and `FleetView.table(width)` come here; the folding stays in
`etgoa.feed_view`, so what a vehicle's state is and how it reads are changed apart.

Layout fits the width it is given: columns that do not fit are left out whole (never cut
mid-word) and the detail lines beneath wrap. The Surprise Index is explained where it is shown
(low = surprising; the threshold from the vehicle's `mission` message or `si_threshold`), with
what re-assesses per the mission's `trigger`: an SI at or below its threshold (`si`, the paper's
rule and what a companion that names no trigger does), or the telemetry's `evidence` reaching
1 / threshold (`evidence`). One vehicle that cannot be rendered (a bug, or input nobody
foresaw) shows as "(unreadable)" and counts in `view.errors`; the others still show.
"""
from __future__ import annotations

import textwrap
from typing import TYPE_CHECKING, Mapping

from etgoa.feed_text import cut, event_text, number_text, position_text, short_text, si_text
from etgoa.feed_values import MAX_GOALS_SHOWN, read_number

if TYPE_CHECKING:  # feed_view imports this module to render: only the annotations go the other way
    from etgoa.feed_view import FleetView, VehicleState

OUTCOME_KINDS = ("delivered", "broken", "stopped")


def lines(view: FleetView) -> list[str]:
    """Plain text: per vehicle a status line, its SI, goals, last events and outcome."""
    out: list[str] = []
    for state in _sorted(view):
        try:
            out.extend(_vehicle_lines(view, state))
        except Exception:  # one unreadable vehicle must not blank the others
            view.errors += 1
            out.append(f"{state.vehicle}: (unreadable)")
    return out


def table(view: FleetView, width: int = 120) -> str:
    """One row per vehicle under a header, its details wrapped beneath; `width` columns at most."""
    width = max(int(width), 20)
    cols = _fitting_columns(width)
    header = " ".join(f"{title:<{w}}" if left else f"{title:>{w}}" for title, w, left, _ in cols).rstrip()
    rows = [header, "-" * len(header)]
    for state in _sorted(view):
        try:
            rows.extend(_vehicle_rows(view, state, cols, width))
        except Exception:  # one unreadable vehicle must not blank the others
            view.errors += 1
            rows.append(f"{cut(state.vehicle, 12):<12} (unreadable)")
    if not view.vehicles:
        rows.append("(no vehicle yet)")
    return "\n".join(rows)


def missed_line(view: FleetView) -> str:
    """What the ground station missed per vehicle, e.g. `2 vehicles; feed messages missed (seq gaps): r1 0, r2 3`."""
    states = _sorted(view)
    per = ", ".join(f"{cut(s.vehicle, 64)} {s.missed}" for s in states)
    return (f"{len(states)} vehicle{'' if len(states) == 1 else 's'}; feed messages missed (seq gaps): "
            f"{per or 'none seen'}")


def outcome_text(state: VehicleState) -> str | None:
    """The episode's end told as it happened, e.g. `broke at (45,15) at step 40 on the way to A1, 5 hits`."""
    last = None
    for event in state.events:
        if event.get("kind") in OUTCOME_KINDS:
            last = event
        elif event.get("kind") == "started":
            last = None  # a new episode began after it
    if last is None:
        return None
    detail = last.get("detail") if isinstance(last.get("detail"), Mapping) else {}
    goal, hits = detail.get("goal"), detail.get("hits")
    where = f"({position_text(state.position)})" if state.position else "(position unknown)"
    hits_text = f", {short_text(hits)} crater hit{'' if hits == 1 else 's'}" if hits is not None else ""
    at = f"at step {short_text(last.get('step'))}"
    if last.get("kind") == "delivered":
        return f"delivered at {short_text(goal)} {where} {at}{hits_text}"
    if last.get("kind") == "broken":
        return f"broke at {where} {at} on the way to {short_text(goal)}{hits_text}"
    return f"stopped at {where} {at}, not delivered (on the way to {short_text(goal)}){hits_text}"


def _sorted(view: FleetView) -> list[VehicleState]:
    return [view.vehicles[name] for name in sorted(view.vehicles)]


def _vehicle_lines(view: FleetView, state: VehicleState) -> list[str]:
    if not _reported(state):
        return [f"{state.vehicle}: {_live(state)}, nothing reported yet"]
    out = [f"{state.vehicle}: {_live(state)} step {short_text(state.step)} goal {short_text(state.goal)} "
           f"conf {number_text(state.confidence)} {short_text(state.label)} pos {position_text(state.position)} "
           f"hits {short_text(state.counts.get('hits'))} mode {short_text(state.mode)} "
           f"item {short_text(state.mission_item)}" + (f" MISSED {state.missed}" if state.missed else "")]
    out.extend(f"  {line}" for line in _details(view, state))
    return out


def _vehicle_rows(view: FleetView, state: VehicleState, cols, width: int) -> list[str]:
    if not _reported(state):
        return [f"{cut(state.vehicle, 12):<12} {_live(state):<4} nothing reported yet"[:width]]
    cells = [cut(get(state), w) for _, w, _, get in cols]
    rows = [" ".join(f"{c:<{w}}" if left else f"{c:>{w}}" for c, (_, w, left, _) in zip(cells, cols)).rstrip()]
    for line in _details(view, state, pairs=True):
        rows.extend(textwrap.wrap(line, width, initial_indent="    ", subsequent_indent="      ",
                                  break_on_hyphens=False) or [""])
    return rows


def _details(view: FleetView, state: VehicleState, pairs: bool = False) -> list[str]:
    """What goes beneath a vehicle's line: SI explained, goals, last events, the outcome."""
    out = []
    if state.si or state.evidence:
        threshold = state.si_threshold or view.si_threshold
        out.append(f"si {si_text(state.si, threshold, _trigger(state), state.evidence)}")
    goals = _goals(state.assessment)
    if goals:
        out.append(f"goals {goals}{_goa(state.assessment)}")
    for event in list(state.events)[-view.events_shown:] if view.events_shown else []:
        out.append(f"event {event_text(event, pairs)}")
    outcome = outcome_text(state)
    if outcome:
        out.append(f"outcome: {outcome}")
    return out


# the table's columns in the order they are dropped last to first when the terminal is narrow:
# (title, width, left-aligned, cell)
COLUMNS = (
    ("VEHICLE", 12, True, lambda s: s.vehicle),
    ("LIVE", 4, True, lambda s: _live(s)),
    ("STEP", 5, False, lambda s: short_text(s.step)),
    ("GOAL", 6, True, lambda s: short_text(s.goal)),
    ("CONF", 5, False, lambda s: number_text(s.confidence)),
    ("LABEL", 15, True, lambda s: short_text(s.label)),  # "highly unlikely" is 15
    ("POS", 7, True, lambda s: position_text(s.position)),
    ("HITS", 4, False, lambda s: short_text(s.counts.get("hits"))),
    ("MODE", 6, True, lambda s: short_text(s.mode)),
    ("ITEM", 4, False, lambda s: short_text(s.mission_item)),
    ("MISSED", 6, False, lambda s: str(s.missed)),  # feed messages lost on the way (seq gaps)
)


def _fitting_columns(width: int):
    cols, used = [], -1
    for col in COLUMNS:
        if used + 1 + col[1] > width:
            break
        cols.append(col)
        used += 1 + col[1]
    return cols


def _reported(state: VehicleState) -> bool:
    """Has the vehicle said anything the status line shows? (else a placeholder row would be all dashes)"""
    return bool(state.telemetry or state.assessment or state.goal is not None or state.step is not None)


def _trigger(state: VehicleState) -> str:
    """The mission's trigger; with no mission heard, evidence in the telemetry says "evidence"
    (only that trigger sends any), else the paper's "si"."""
    if state.trigger is not None:
        return state.trigger
    return "evidence" if state.evidence else "si"


def _live(state: VehicleState) -> str:
    return {None: "?", True: "yes", False: "GONE"}[state.alive]


def _goals(assessment: Mapping | None) -> str:
    goals = assessment.get("goals") if assessment else None
    if not isinstance(goals, list):
        return ""
    parts = []
    for entry in goals[:MAX_GOALS_SHOWN]:
        if isinstance(entry, Mapping):
            parts.append(f"{short_text(entry.get('name'))} {number_text(entry.get('confidence'))} "
                         f"{short_text(entry.get('label'))}")
    chosen = assessment.get("chosen")
    return " | ".join(parts) + (f"  -> {short_text(chosen)}" if chosen is not None else "")


def _goa(assessment: Mapping | None) -> str:
    if not assessment:
        return ""
    bits = [f"{short_text(assessment.get('trigger'))} @{short_text(assessment.get('step'))}"]
    if assessment.get("rollouts") is not None:
        bits.append(f"{short_text(assessment.get('rollouts'))} rollouts")
    if read_number(assessment.get("compute_ms")) is not None:
        bits.append(f"{number_text(assessment.get('compute_ms'), 0)} ms")
    return "  (" + ", ".join(bits) + ")"
