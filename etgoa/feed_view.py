"""The ground station's view: folds feed messages into per-vehicle state and renders text.

Pure (no zenoh, no I/O): `etgoa gcs` feeds it from its subscribers, `etgoa run` in-process.
Every fold tolerates missing keys and wrong types: a field it cannot read stays as it was.
The feed is unauthenticated unless deployed as docs/feed.md "Security" says, so every value
is hostile until checked: numbers are read with bounds (confidence in [0, 1], times within
EPOCH_RANGE), text is cut to MAX_TEXT, the table holds at most MAX_VEHICLES (the gone and
the longest silent go first), and no exception leaves `fold` or the renderers.

    view = FleetView()
    view.fold(Message("etgoa/rover1/telemetry", "rover1", "telemetry", {...}))
    print("\\n".join(view.lines()))      # plain text, one line per vehicle (+ goals, events)
    print(view.table())                 # the compact table a terminal redraws
"""
from __future__ import annotations

import collections
import json
import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

from companion import feed_schema as fs

MAX_VEHICLES = 64  # vehicles the view keeps; a newcomer evicts a gone one, else the longest silent
MAX_ID_LEN = 64  # a vehicle id longer than this is not shown at all
MAX_TEXT = 48  # characters of any one value rendered
MAX_GOALS_SHOWN = 12
EPOCH_RANGE = (0.0, 4102444800.0)  # event times outside 1970..2100 are unknown ("--:--:--")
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
    assessment: dict | None = None
    telemetry: dict | None = None
    events: collections.deque = field(default_factory=lambda: collections.deque(maxlen=20))
    received: collections.Counter = field(default_factory=collections.Counter)


class FleetView:
    """Per-vehicle state folded from feed messages; `version` grows with every change."""

    def __init__(self, *, events_shown: int = 3, max_vehicles: int = MAX_VEHICLES):
        self.events_shown = events_shown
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

    def _status(self, state: VehicleState, msg: Mapping) -> bool:
        changed = False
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
        """Plain text: per vehicle a status line, its goals line, and its last events."""
        out: list[str] = []
        for state in self._sorted():
            try:
                out.extend(self._vehicle_lines(state))
            except Exception:  # one unreadable vehicle must not blank the others
                self.errors += 1
                out.append(f"{state.vehicle}: (unreadable)")
        return out

    def _vehicle_lines(self, state: VehicleState) -> list[str]:
        out: list[str] = []
        out.append(f"{state.vehicle}: {_live(state)} step {_text(state.step)} goal {_text(state.goal)} "
                   f"conf {_fmt(state.confidence)} {_text(state.label)} si {_si(state.si)} "
                   f"pos {_pos(state.position)} hits {_text(state.counts.get('hits'))} "
                   f"mode {_text(state.mode)} item {_text(state.mission_item)}")
        goals = _goals(state.assessment)
        if goals:
            out.append(f"  goals {goals}{_goa(state.assessment)}")
        for event in list(state.events)[-self.events_shown:] if self.events_shown else []:
            out.append(f"  event {event_text(event)}")
        return out

    def table(self, width: int = 120) -> str:
        """A compact table, one row per vehicle with its goals and last event beneath."""
        header = (f"{'VEHICLE':<12} {'LIVE':<5} {'STEP':>5} {'GOAL':<6} {'CONF':>5} {'LABEL':<10} "
                  f"{'SI craters/dust':<16} {'POS':<9} {'HITS':>4} {'MODE':<6} {'ITEM':>4}")
        rows = [header[:width], "-" * min(width, len(header))]
        for state in self._sorted():
            try:
                rows.extend(self._vehicle_rows(state, width))
            except Exception:  # one unreadable vehicle must not blank the others
                self.errors += 1
                rows.append(f"{state.vehicle[:12]:<12} (unreadable)")
        if not self.vehicles:
            rows.append("(no vehicle yet)")
        return "\n".join(rows)

    def _vehicle_rows(self, state: VehicleState, width: int) -> list[str]:
        rows: list[str] = []
        rows.append((f"{state.vehicle[:12]:<12} {_live(state):<5} {_text(state.step):>5} "
                     f"{_text(state.goal)[:6]:<6} {_fmt(state.confidence):>5} {_text(state.label)[:10]:<10} "
                     f"{_si(state.si)[:16]:<16} {_pos(state.position)[:9]:<9} "
                     f"{_text(state.counts.get('hits')):>4} {_text(state.mode)[:6]:<6} "
                     f"{_text(state.mission_item):>4}")[:width])
        goals = _goals(state.assessment)
        if goals:
            rows.append(f"    {goals}{_goa(state.assessment)}"[:width])
        for event in list(state.events)[-self.events_shown:] if self.events_shown else []:
            rows.append(f"    {event_text(event)}"[:width])
        return rows

    def _sorted(self) -> list[VehicleState]:
        return [self.vehicles[name] for name in sorted(self.vehicles)]


def event_text(event: Mapping) -> str:
    detail = event.get("detail")
    detail_text = ""
    if isinstance(detail, Mapping) and detail:
        detail_text = " " + json.dumps(detail, separators=(",", ":"), default=str)[:80]
    return f"{_clock(event.get('time'))} step {_text(event.get('step'))} {_text(event.get('kind'))}{detail_text}"


def _older(msg: Mapping, current: Mapping | None) -> bool:
    """True when `msg` is older than what we hold (a status reply racing live messages)."""
    if not current:
        return False
    new, old = _num(msg.get("time")), _num(current.get("time"))
    return new is not None and old is not None and new < old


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


def _si(si: Mapping) -> str:
    return f"{_fmt(si.get('craters'), 3)}/{_fmt(si.get('dust'), 3)}" if si else "-"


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
