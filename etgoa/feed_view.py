"""The ground station's view: folds feed messages into per-vehicle state and renders text.

Pure (no zenoh, no I/O): `etgoa gcs` feeds it from its subscribers, `etgoa run` in-process.
Every fold tolerates missing keys and wrong types: a field it cannot read stays as it was.
The feed is unauthenticated unless deployed as docs/feed.md "Security" says, so every value
is hostile until checked: numbers are read with bounds (confidence in [0, 1], times within
EPOCH_RANGE), text is cut to MAX_TEXT, the table holds at most MAX_VEHICLES (the gone and
the longest silent go first), and no exception leaves `fold` or the renderers.

    view = FleetView()
    view.fold(Message("etgoa/rover1/telemetry", "rover1", "telemetry", {...}))
    print("\\n".join(view.lines()))      # plain text: per vehicle a line, its SI, goals, events, outcome
    print(view.table(width))            # the table a terminal redraws, fitted to `width` columns

Layout fits the width it is given: columns that do not fit are left out whole (never cut
mid-word) and the detail lines beneath wrap. The Surprise Index is explained where it is shown
(low = surprising; the threshold from the vehicle's `mission` message or `si_threshold`), with
what re-assesses per the mission's `trigger`: an SI at or below its threshold (`si`, the paper's
rule and what a companion that names no trigger does), or the telemetry's `evidence` reaching
1 / threshold (`evidence`).
Values are formatted by `etgoa.feed_text`.
"""
from __future__ import annotations

import collections
import textwrap
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

from etgoa_msgs import feed_schema as fs
from etgoa.feed_text import (  # noqa: F401  (EPOCH_RANGE, MAX_TEXT, event_text: re-exported for callers)
    EPOCH_RANGE,
    MAX_GOALS_SHOWN,
    MAX_TEXT,
    _clock,
    _cut,
    _epoch,
    _fmt,
    _num,
    _pos,
    _text,
    _unit,
    event_text,
    evidence_levels,
    read_trigger,
    si_text,
)

MAX_VEHICLES = 64  # vehicles the view keeps; a newcomer evicts a gone one, else the longest silent
MAX_ID_LEN = 64  # a vehicle id longer than this is not shown at all
OUTCOME_KINDS = ("delivered", "broken", "stopped")
KNOWN_CHANNELS = frozenset(fs.CHANNELS + fs.MAP_CHANNELS + (fs.STATUS, fs.ALIVE))


@dataclass
class Message:
    """One thing the ground station received, as `--json` prints it and `--record` keeps it.

    channel is assessment | telemetry | event | status | alive, or another leaf key name;
    payload is the decoded JSON object (None for alive); alive is set for channel "alive".
    """
    key: str
    vehicle: str
    channel: str
    payload: dict | None = None
    received: float = field(default_factory=time.time)
    alive: bool | None = None

    def to_json(self) -> dict:
        out: dict[str, Any] = {"key": self.key, "vehicle": self.vehicle, "channel": self.channel,
                               "received": self.received}
        if self.alive is not None:
            out["alive"] = self.alive
        if self.payload is not None:
            out["payload"] = self.payload
        return out


@dataclass
class VehicleState:
    vehicle: str
    alive: bool | None = None  # None until a liveliness token (or its loss) was seen
    first_seen: float = 0.0
    last_seen: float = 0.0
    goal: Any = None
    confidence: float | None = None
    label: Any = None
    si: dict = field(default_factory=dict)
    step: Any = None
    position: tuple | None = None
    counts: dict = field(default_factory=dict)  # craters / dust / hits from telemetry
    mode: Any = None
    mission_item: Any = None
    si_threshold: dict = field(default_factory=dict)  # marginal -> delta, from the `mission` message
    trigger: str | None = None  # "si" | "evidence" from the `mission` message; None before one came
    evidence: dict = field(default_factory=dict)  # marginal -> level (evidence_levels), from telemetry
    assessment: dict | None = None
    telemetry: dict | None = None
    events: collections.deque = field(default_factory=lambda: collections.deque(maxlen=20))
    received: collections.Counter = field(default_factory=collections.Counter)


class FleetView:
    """Per-vehicle state folded from feed messages; `version` grows with every change."""

    def __init__(self, *, events_shown: int = 3, max_vehicles: int = MAX_VEHICLES, si_threshold=None):
        self.events_shown = events_shown
        self.si_threshold = dict(si_threshold or {})  # for vehicles that announce none (no `mission` message)
        self.max_vehicles = max_vehicles
        self.vehicles: dict[str, VehicleState] = {}
        self.version = 0
        self.errors = 0  # messages a fold could not take (a bug, or input nobody foresaw)
        self.evicted = 0

    # ---- folding -----------------------------------------------------------------------------

    def fold(self, message: Message) -> bool:
        """Fold one message in; False when it carried nothing the view shows. Never raises."""
        try:
            return self._fold(message)
        except Exception:  # a hostile payload costs that message, never the ground station
            self.errors += 1
            return False

    def _fold(self, message: Message) -> bool:
        if not isinstance(message.vehicle, str) or not 0 < len(message.vehicle) <= MAX_ID_LEN:
            return False
        received = _num(message.received)
        state = self._vehicle(message.vehicle, received if received is not None else time.time())
        state.received[message.channel if message.channel in KNOWN_CHANNELS else "other"] += 1
        if message.channel == fs.ALIVE:
            changed = state.alive != message.alive
            state.alive = bool(message.alive)
        elif message.payload is None:
            return False
        elif message.channel == "assessment":
            changed = self._assessment(state, message.payload)
        elif message.channel == "telemetry":
            changed = self._telemetry(state, message.payload)
        elif message.channel == "event":
            changed = self._event(state, message.payload)
        elif message.channel == fs.STATUS:
            changed = self._status(state, message.payload)
        elif message.channel == "mission":
            changed = self._mission(state, message.payload)
        else:
            return False
        if changed:
            self.version += 1
        return changed

    def _vehicle(self, vehicle: str, now: float) -> VehicleState:
        state = self.vehicles.get(vehicle)
        if state is None:
            while len(self.vehicles) >= self.max_vehicles:
                self._evict()
            state = self.vehicles[vehicle] = VehicleState(vehicle, first_seen=now)
            self.version += 1
        state.last_seen = max(state.last_seen, now)
        return state

    def _evict(self) -> None:
        """Drop the vehicle whose token is gone (else the one silent longest)."""
        victim = min(self.vehicles.values(), key=lambda v: (v.alive is not False, v.last_seen))
        del self.vehicles[victim.vehicle]
        self.evicted += 1

    def _assessment(self, state: VehicleState, msg: Mapping) -> bool:
        if _older(msg, state.assessment):
            return False
        state.assessment = dict(msg)
        si = msg.get("si")
        if isinstance(si, Mapping):
            state.si = dict(si)
        self._summarize(state)
        return True

    def _telemetry(self, state: VehicleState, msg: Mapping) -> bool:
        if _older(msg, state.telemetry):
            return False
        state.telemetry = dict(msg)
        state.step = msg.get("step", state.step)
        if "x" in msg or "y" in msg:
            state.position = (msg.get("x"), msg.get("y"))
        for name in ("craters", "dust", "hits"):
            if name in msg:
                state.counts[name] = msg[name]
        si = msg.get("si")
        if isinstance(si, Mapping):
            state.si = dict(si)
        evidence = msg.get("evidence")
        if isinstance(evidence, Mapping):
            state.evidence = evidence_levels(evidence)
        state.mode = msg.get("mode", state.mode)
        state.mission_item = msg.get("mission_item", state.mission_item)
        self._summarize(state)
        return True

    def _event(self, state: VehicleState, msg: Mapping) -> bool:
        ident = (_epoch(msg.get("time")), msg.get("kind"), msg.get("step"))
        if any((e.get("time"), e.get("kind"), e.get("step")) == ident for e in state.events):
            return False  # the status reply repeats events the subscriber already had
        event = dict(msg)
        event["time"] = _epoch(msg.get("time"))  # validated once: sorting and rendering trust it
        state.events.append(event)
        return True

    def _mission(self, state: VehicleState, msg: Mapping) -> bool:
        """The SI thresholds (delta per marginal, in [0, 1]) and the trigger that reads them."""
        trigger = read_trigger(msg.get("trigger"))  # every mission names it, or is from before there was a choice
        changed = trigger != state.trigger
        state.trigger = trigger
        th = msg.get("si_threshold")
        if not isinstance(th, Mapping):
            return changed
        kept = {str(k)[:MAX_TEXT]: _unit(v) for k, v in list(th.items())[:MAX_GOALS_SHOWN]}
        kept = {k: v for k, v in kept.items() if v is not None}
        changed |= kept != state.si_threshold
        state.si_threshold = kept
        return changed

    def _status(self, state: VehicleState, msg: Mapping) -> bool:
        changed = False
        mission = msg.get("mission")
        if isinstance(mission, Mapping):
            changed |= self._mission(state, mission)
        for channel, fold in (("assessment", self._assessment), ("telemetry", self._telemetry)):
            part = msg.get(channel)
            if isinstance(part, Mapping):
                changed |= fold(state, part)
        events = msg.get("events")
        if isinstance(events, list):
            for event in events:
                if isinstance(event, Mapping):
                    changed |= self._event(state, event)
            ordered = sorted(state.events, key=lambda e: e.get("time") or 0.0)
            state.events.clear()
            state.events.extend(ordered)
        if state.goal is None and msg.get("goal") is not None:
            state.goal, state.label = msg.get("goal"), msg.get("label")
            state.confidence = _unit(msg.get("confidence"))
            changed = True
        return changed

    def _summarize(self, state: VehicleState) -> None:
        current = fs.summary(state.assessment, state.telemetry)
        state.goal, state.confidence, state.label = current["goal"], _unit(current["confidence"]), current["label"]

    # ---- rendering ---------------------------------------------------------------------------

    def lines(self) -> list[str]:
        """Plain text: per vehicle a status line, its SI, goals, last events and outcome."""
        out: list[str] = []
        for state in self._sorted():
            try:
                out.extend(self._vehicle_lines(state))
            except Exception:  # one unreadable vehicle must not blank the others
                self.errors += 1
                out.append(f"{state.vehicle}: (unreadable)")
        return out

    def _vehicle_lines(self, state: VehicleState) -> list[str]:
        if not _reported(state):
            return [f"{state.vehicle}: {_live(state)}, nothing reported yet"]
        out = [f"{state.vehicle}: {_live(state)} step {_text(state.step)} goal {_text(state.goal)} "
               f"conf {_fmt(state.confidence)} {_text(state.label)} pos {_pos(state.position)} "
               f"hits {_text(state.counts.get('hits'))} mode {_text(state.mode)} item {_text(state.mission_item)}"]
        out.extend(f"  {line}" for line in self._details(state))
        return out

    def _details(self, state: VehicleState, pairs: bool = False) -> list[str]:
        """What goes beneath a vehicle's line: SI explained, goals, last events, the outcome."""
        out = []
        if state.si or state.evidence:
            threshold = state.si_threshold or self.si_threshold
            out.append(f"si {si_text(state.si, threshold, _trigger(state), state.evidence)}")
        goals = _goals(state.assessment)
        if goals:
            out.append(f"goals {goals}{_goa(state.assessment)}")
        for event in list(state.events)[-self.events_shown:] if self.events_shown else []:
            out.append(f"event {event_text(event, pairs)}")
        outcome = outcome_text(state)
        if outcome:
            out.append(f"outcome: {outcome}")
        return out

    def table(self, width: int = 120) -> str:
        """One row per vehicle under a header, its details wrapped beneath; `width` columns at most."""
        width = max(int(width), 20)
        cols = _fitting_columns(width)
        header = " ".join(f"{title:<{w}}" if left else f"{title:>{w}}" for title, w, left, _ in cols).rstrip()
        rows = [header, "-" * len(header)]
        for state in self._sorted():
            try:
                rows.extend(self._vehicle_rows(state, cols, width))
            except Exception:  # one unreadable vehicle must not blank the others
                self.errors += 1
                rows.append(f"{_cut(state.vehicle, 12):<12} (unreadable)")
        if not self.vehicles:
            rows.append("(no vehicle yet)")
        return "\n".join(rows)

    def _vehicle_rows(self, state: VehicleState, cols, width: int) -> list[str]:
        if not _reported(state):
            return [f"{_cut(state.vehicle, 12):<12} {_live(state):<4} nothing reported yet"[:width]]
        cells = [_cut(get(state), w) for _, w, _, get in cols]
        rows = [" ".join(f"{c:<{w}}" if left else f"{c:>{w}}" for c, (_, w, left, _) in zip(cells, cols)).rstrip()]
        for line in self._details(state, pairs=True):
            rows.extend(textwrap.wrap(line, width, initial_indent="    ", subsequent_indent="      ",
                                      break_on_hyphens=False) or [""])
        return rows

    def _sorted(self) -> list[VehicleState]:
        return [self.vehicles[name] for name in sorted(self.vehicles)]


# the table's columns in the order they are dropped last to first when the terminal is narrow:
# (title, width, left-aligned, cell)
COLUMNS = (
    ("VEHICLE", 12, True, lambda s: s.vehicle),
    ("LIVE", 4, True, lambda s: _live(s)),
    ("STEP", 5, False, lambda s: _text(s.step)),
    ("GOAL", 6, True, lambda s: _text(s.goal)),
    ("CONF", 5, False, lambda s: _fmt(s.confidence)),
    ("LABEL", 15, True, lambda s: _text(s.label)),  # "highly unlikely" is 15
    ("POS", 7, True, lambda s: _pos(s.position)),
    ("HITS", 4, False, lambda s: _text(s.counts.get("hits"))),
    ("MODE", 6, True, lambda s: _text(s.mode)),
    ("ITEM", 4, False, lambda s: _text(s.mission_item)),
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
    where = f"({_pos(state.position)})" if state.position else "(position unknown)"
    hits_text = f", {_text(hits)} crater hit{'' if hits == 1 else 's'}" if hits is not None else ""
    at = f"at step {_text(last.get('step'))}"
    if last.get("kind") == "delivered":
        return f"delivered at {_text(goal)} {where} {at}{hits_text}"
    if last.get("kind") == "broken":
        return f"broke at {where} {at} on the way to {_text(goal)}{hits_text}"
    return f"stopped at {where} {at}, not delivered (on the way to {_text(goal)}){hits_text}"


def _older(msg: Mapping, current: Mapping | None) -> bool:
    """True when `msg` is older than what we hold (a status reply racing live messages)."""
    if not current:
        return False
    new, old = _num(msg.get("time")), _num(current.get("time"))
    return new is not None and old is not None and new < old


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
            parts.append(f"{_text(entry.get('name'))} {_fmt(entry.get('confidence'))} {_text(entry.get('label'))}")
    chosen = assessment.get("chosen")
    return " | ".join(parts) + (f"  -> {_text(chosen)}" if chosen is not None else "")


def _goa(assessment: Mapping | None) -> str:
    if not assessment:
        return ""
    bits = [f"{_text(assessment.get('trigger'))} @{_text(assessment.get('step'))}"]
    if assessment.get("rollouts") is not None:
        bits.append(f"{_text(assessment.get('rollouts'))} rollouts")
    if _num(assessment.get("compute_ms")) is not None:
        bits.append(f"{_fmt(assessment.get('compute_ms'), 0)} ms")
    return "  (" + ", ".join(bits) + ")"


