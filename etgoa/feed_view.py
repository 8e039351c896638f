"""The ground station's view: feed messages folded into per-vehicle state.

Pure (no zenoh, no I/O): `etgoa gcs` feeds it from its `GroundStation`. Every fold tolerates
missing keys and wrong types: a field it cannot read stays as it was. The feed is
unauthenticated unless deployed as docs/feed.md "Security" says, so every value is hostile
until checked: values are read through `etgoa.feed_values` (numbers with bounds, names cut
to MAX_TEXT), the view holds at most MAX_VEHICLES (the gone and the longest silent go
first), and no exception leaves `fold` or the renderers.

    view = FleetView()
    view.fold(Message("etgoa/rover1/telemetry", "rover1", "telemetry", {...}))
    print("\\n".join(view.lines()))      # plain text: per vehicle a line, its SI, goals, events, outcome
    print(view.table(width))            # the table a terminal redraws, fitted to `width` columns

The text is laid out by `etgoa.feed_layout`.
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

from etgoa_msgs import feed_schema as fs
from etgoa import feed_layout
from etgoa.feed_order import mark, stale
from etgoa.feed_values import (
    MAX_GOALS_SHOWN,
    MAX_TEXT,
    evidence_levels,
    read_epoch,
    read_number,
    read_trigger,
    read_unit,
)

MAX_VEHICLES = 64  # vehicles the view keeps; a newcomer evicts a gone one, else the longest silent
MAX_ID_LEN = 64  # a vehicle id longer than this is not shown at all
KNOWN_CHANNELS = frozenset(fs.CHANNELS + fs.MAP_CHANNELS + (fs.STATUS, fs.ALIVE))


@dataclass
class Message:
    """One thing the ground station received, as `--json` prints it and `--record` keeps it.

    channel is assessment | telemetry | event | status | alive, or another leaf key name;
    payload is the decoded JSON object (None for alive); alive is set for channel "alive";
    missed is the vehicle's feed messages lost so far (seq gaps), set by the GroundStation.
    """
    key: str
    vehicle: str
    channel: str
    payload: dict | None = None
    received: float = field(default_factory=time.time)
    alive: bool | None = None
    missed: int | None = None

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
    marks: dict = field(default_factory=dict)  # channel -> feed_order.Mark of the message held
    stale: int = 0  # telemetry and assessments dropped as older copies of what is held
    missed: int = 0  # feed messages lost on the way (seq gaps), as the GroundStation counted them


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
        self._received = 0.0  # the receiver's clock for the message being folded (feed_order)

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
        received = read_number(message.received)
        received = self._received = received if received is not None else time.time()
        state = self._vehicle(message.vehicle, received)
        state.received[message.channel if message.channel in KNOWN_CHANNELS else "other"] += 1
        if isinstance(message.missed, int) and not isinstance(message.missed, bool) and message.missed >= 0:
            changed_missed = message.missed != state.missed
            state.missed = message.missed
            if changed_missed:
                self.version += 1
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

    def _newer(self, state: VehicleState, channel: str, msg: Mapping) -> bool:
        new = mark(msg, self._received)
        if stale(new, state.marks.get(channel)):
            state.stale += 1
            return False
        state.marks[channel] = new
        return True

    def _assessment(self, state: VehicleState, msg: Mapping) -> bool:
        if not self._newer(state, "assessment", msg):
            return False
        state.assessment = dict(msg)
        si = msg.get("si")
        if isinstance(si, Mapping):
            state.si = dict(si)
        self._summarize(state)
        return True

    def _telemetry(self, state: VehicleState, msg: Mapping) -> bool:
        if not self._newer(state, "telemetry", msg):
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
        ident = (read_epoch(msg.get("time")), msg.get("kind"), msg.get("step"))
        if any((e.get("time"), e.get("kind"), e.get("step")) == ident for e in state.events):
            return False  # the status reply repeats events the subscriber already had
        event = dict(msg)
        event["time"] = read_epoch(msg.get("time"))  # validated once: sorting and rendering trust it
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
        kept = {str(k)[:MAX_TEXT]: read_unit(v) for k, v in list(th.items())[:MAX_GOALS_SHOWN]}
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
            state.confidence = read_unit(msg.get("confidence"))
            changed = True
        return changed

    def _summarize(self, state: VehicleState) -> None:
        current = fs.summary(state.assessment, state.telemetry)
        state.goal, state.label = current["goal"], current["label"]
        state.confidence = read_unit(current["confidence"])

    # ---- rendering (etgoa.feed_layout) --------------------------------------------------------

    def lines(self) -> list[str]:
        """Plain text: per vehicle a status line, its SI, goals, last events and outcome."""
        return feed_layout.lines(self)

    def table(self, width: int = 120) -> str:
        """One row per vehicle under a header, its details wrapped beneath; `width` columns at most."""
        return feed_layout.table(self, width)

    def missed_line(self) -> str:
        """`3 vehicles; feed messages missed (seq gaps): rover1 0, rover2 0, rover3 0`"""
        return feed_layout.missed_line(self)

