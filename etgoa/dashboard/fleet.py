"""The dashboard's fleet state: feed messages folded into per-vehicle JSON the page draws.

Pure (no zenoh, no HTTP): `Fleet.fold(message)` takes the `etgoa.feed_view.Message`s that
`GroundStation` queues and returns the changed vehicle's state as a dict (or None when the
message changed nothing), which the server sends to every page as one server-sent event. The
page only renders these dicts: this module is the one place the feed is interpreted, so a
late-joining browser (which gets `snapshot()`) and a live one see the same thing.

Every fold tolerates missing keys and wrong types (a field it cannot read stays as it was),
so a malformed payload never raises. Everything kept is bounded, because each change is sent
whole to every page: at most MAX_VEHICLES vehicles (as the gcs), MAX_GOALS_SHOWN goals per
assessment, MAX_HAZARDS hazards, PATH_KEPT / HISTORY_KEPT / EVENTS_KEPT entries, a grid of at
most MAX_GRID cells a side (a larger `size` is not drawn as one: the page would build millions
of SVG lines); the server refuses to send a state over its MAX_EVENT_BYTES all the same.

A fleet of twenty cannot be sent whole on every change: a page shows one line per vehicle
(`Vehicle.summary_json()`, a few hundred bytes: goal, confidence, label, link, last assessment,
messages missed) and the whole state only of the vehicle(s) it selected (server.py's `detail`).
`Fleet.update(message)` says which vehicle changed and whether its line did, so the server
encodes each only when some page wants it.

What re-assesses depends on the mission's `trigger` (`si`: an SI at or below its threshold
delta, the paper's rule and what a mission that names none means; `evidence`: the telemetry's
`evidence` for a marginal reaching 1 / delta); each state says which as `trigger`.
"""
from __future__ import annotations

import collections
import threading
import time
from typing import Any, Mapping

from etgoa_msgs import feed_schema as fs
from etgoa.feed_values import MAX_GOALS_SHOWN, MAX_TEXT, evidence_levels, read_number, read_trigger
from etgoa.feed_order import mark, stale
from etgoa.feed_view import MAX_ID_LEN, MAX_VEHICLES, Message
from etgoa.dashboard.story import Story

PATH_KEPT = 5000  # points of the path so far (an episode is a few hundred steps)
HISTORY_KEPT = 500  # assessments kept for the confidence chart
EVENTS_KEPT = 50
MAX_HAZARDS = 500  # believed or seen hazards drawn (a spec has tens)
MAX_GRID = 1000  # cells a side; the shipped specs are 50
MAX_DETAIL = 16  # keys of an event's detail


def _int(value: Any) -> int | None:
    number = read_number(value)
    return int(number) if number is not None and number == int(number) else None


def _si(value: Any) -> dict:
    """SI per marginal: a few entries at most (a hostile feed could send thousands of rows to draw)."""
    if not isinstance(value, Mapping):
        return {}
    return {str(k)[:MAX_TEXT]: read_number(v) for k, v in list(value.items())[:MAX_GOALS_SHOWN]}


def _plain(value: Any) -> Any:
    """A scalar the page can show as is (finite numbers, short strings, bools, None), else None."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return value[:200]
    if isinstance(value, int):
        return value if abs(value) < 2 ** 53 else None
    return read_number(value)


def _text(value: Any) -> str | None:
    return None if value is None else str(value)[:200]


def _items(value: Any, limit: int) -> list:
    return value[:limit] if isinstance(value, list) else []


def _hazards(value: Any) -> list[dict]:
    return fs.hazard_list(_items(value, MAX_HAZARDS))


def _size(value: Any) -> list | None:
    """The grid's [width, height]: whole cells in 1..MAX_GRID, else None (no map geometry)."""
    size = [_int(v) for v in _items(value, 2)]
    return size if len(size) == 2 and all(v is not None and 1 <= v <= MAX_GRID for v in size) else None


def _point(value: Any) -> list | None:
    point = [read_number(v) for v in _items(value, 2)]
    return point if len(point) == 2 and all(v is not None and abs(v) <= 10 * MAX_GRID for v in point) else None


class Vehicle:
    """One vehicle as the page sees it; `to_json()` is the SSE event's data."""

    def __init__(self, name: str, mission: dict | None = None, mission_source: str | None = None):
        self.name = name
        self.alive: bool | None = None
        self.link = "unknown"  # ok | lost | unknown, from link_lost / link_restored events
        self.mission, self.mission_source = mission, mission_source
        self.telemetry: dict = {}
        self.telemetry_time: float | None = None
        self.path: collections.deque = collections.deque(maxlen=PATH_KEPT)  # [step, x, y]
        self.goals: list[dict] = []  # the latest assessment's goals
        self.assessment: dict = {}  # step, trigger, chosen, rollouts, compute_ms, time
        self.history: collections.deque = collections.deque(maxlen=HISTORY_KEPT)
        self.events: collections.deque = collections.deque(maxlen=EVENTS_KEPT)
        self.belief: dict | None = None
        self.story = Story()  # the timelines: what was chosen when, predicted, happened (story.py)
        self.summary = {"goal": None, "confidence": None, "label": None}
        self.feed_time: float | None = None  # `time` of the newest message folded (latency)
        self.received: float | None = None
        self.now: float | None = None  # the receiver's clock for the message being folded (feed_order)
        self.marks: dict = {}  # channel -> feed_order.Mark of the message held
        self.stale = 0  # telemetry and assessments dropped as older copies of what is held
        self.missed = 0  # feed messages lost on the way (seq gaps), as the GroundStation counted them
        self._line: dict | None = None  # the overview line last sent (summary_json without the clocks)

    def _newer(self, channel: str, msg: Mapping) -> bool:
        new = mark(msg, self.now if self.now is not None else time.time())
        if stale(new, self.marks.get(channel)):
            self.stale += 1
            return False
        self.marks[channel] = new
        return True

    # ---- folds: each returns True when something the page shows changed -------------------

    def telemetry_fold(self, msg: Mapping) -> bool:
        t = read_number(msg.get("time"))
        if not self._newer("telemetry", msg):
            return False  # a status reply racing the live feed
        step, x, y = _int(msg.get("step")), read_number(msg.get("x")), read_number(msg.get("y"))
        last = self.path[-1] if self.path else None
        if step is not None and last is not None and last[0] is not None and step < last[0]:
            self.path.clear()  # a new episode (or a restarted vehicle) counts from 0 again
            self.history.clear()
            self.story.clear()
        if _point([x, y]) and (last is None or last[0] != step or last[1:] != [x, y]):
            self.path.append([step, x, y])
        keep = ("step", "x", "y", "lat", "lon", "craters", "dust", "hits", "mode", "mission_item", "goal")
        self.telemetry = {k: _plain(msg.get(k)) for k in keep}
        self.telemetry["si"] = _si(msg.get("si"))
        self.telemetry["evidence"] = evidence_levels(msg.get("evidence"))
        self.telemetry["confidence"] = read_number(msg.get("confidence"))
        seen = msg.get("seen")  # the detections in view this step, when the companion sends them
        self.telemetry["seen"] = _hazards(seen) if isinstance(seen, list) else None
        self.telemetry_time = t if t is not None else self.telemetry_time
        self.story.telemetry(msg)
        self._summarize()
        return True

    def assessment_fold(self, msg: Mapping) -> bool:
        step, when = _int(msg.get("step")), read_number(msg.get("time"))
        if when is not None and any(h["time"] == when for h in self.history):
            return False  # the status reply repeats the assessment we already have
        if not self._newer("assessment", msg):
            return False
        goals = []
        for entry in _items(msg.get("goals"), MAX_GOALS_SHOWN):
            if isinstance(entry, Mapping) and entry.get("name") is not None:
                goals.append({"name": str(entry["name"])[:MAX_TEXT], "confidence": read_number(entry.get("confidence")),
                              "label": _text(entry.get("label")),
                              "success_probability": read_number(entry.get("success_probability"))})
        self.goals = goals
        self.assessment = {"step": step, "trigger": _text(msg.get("trigger")), "chosen": _text(msg.get("chosen")),
                           "rollouts": _int(msg.get("rollouts")), "compute_ms": read_number(msg.get("compute_ms")),
                           "time": when, "si": _si(msg.get("si"))}
        self.history.append({"step": step, "time": when, "trigger": self.assessment["trigger"],
                             "chosen": self.assessment["chosen"],
                             "confidence": {g["name"]: g["confidence"] for g in goals}})
        self.story.assessment(step, msg, goals)
        self._summarize()
        return True

    def event_fold(self, msg: Mapping) -> bool:
        ident = (read_number(msg.get("time")), _text(msg.get("kind")), _int(msg.get("step")))
        if any((e["time"], e["kind"], e["step"]) == ident for e in self.events):
            return False
        detail = msg.get("detail") if isinstance(msg.get("detail"), Mapping) else {}
        self.events.append({"time": ident[0], "kind": ident[1], "step": ident[2],
                            "detail": {str(k)[:50]: _plain(v) for k, v in list(detail.items())[:MAX_DETAIL]}})
        if len(self.events) > 1 and (self.events[-2]["time"] or 0) > (ident[0] or 0):
            ordered = sorted(self.events, key=lambda e: e["time"] or 0.0)  # status replies come late
            self.events.clear()
            self.events.extend(ordered)
        self.story.event(ident[1], ident[2], detail)
        if ident[1] == "link_lost":
            self.link = "lost"
        elif ident[1] in ("link_restored", "started"):
            self.link = "ok"
        return True

    def mission_fold(self, msg: Mapping) -> bool:
        goals = [{"name": str(g.get("name"))[:MAX_TEXT], "point": _point([g.get("x"), g.get("y")])}
                 for g in _items(msg.get("goals"), MAX_GOALS_SHOWN) if isinstance(g, Mapping)]
        mission = {"name": _text(msg.get("name")), "size": _size(msg.get("size")), "start": _point(msg.get("start")),
                   "goals": [{"name": g["name"], "x": g["point"][0], "y": g["point"][1]} for g in goals if g["point"]],
                   "fov_radius": read_number(msg.get("fov_radius")),
                   "reach_radius": read_number(msg.get("reach_radius")),
                   "breaking_hits": _int(msg.get("breaking_hits")), "si_threshold": _si(msg.get("si_threshold")),
                   "trigger": read_trigger(msg.get("trigger"))}
        if mission == self.mission and self.mission_source == "feed":
            return False
        self.mission, self.mission_source = mission, "feed"
        return True

    def belief_fold(self, msg: Mapping) -> bool:
        hazards = msg.get("hazards")
        if not isinstance(hazards, list):
            return False
        self.belief = {"step": _int(msg.get("step")), "time": read_number(msg.get("time")),
                       "hazards": _hazards(hazards)}
        return True

    def status_fold(self, msg: Mapping) -> bool:
        changed = False
        for channel, fold in (("mission", self.mission_fold), ("belief", self.belief_fold),
                              ("assessment", self.assessment_fold), ("telemetry", self.telemetry_fold)):
            if isinstance(msg.get(channel), Mapping):
                changed |= fold(msg[channel])
        for event in msg.get("events") if isinstance(msg.get("events"), list) else ():
            if isinstance(event, Mapping):
                changed |= self.event_fold(event)
        if self.summary["goal"] is None and msg.get("goal") is not None:
            self.summary = {"goal": _text(msg.get("goal")), "confidence": read_number(msg.get("confidence")),
                            "label": _text(msg.get("label"))}
            changed = True
        return changed

    def _summarize(self) -> None:
        assessment = {"chosen": self.assessment.get("chosen"), "goals": self.goals}
        self.summary = fs.summary(assessment, self.telemetry)

    def trigger(self) -> str:
        """The mission's; with none known, evidence in the telemetry says "evidence" (only that
        trigger sends any), else the paper's "si"."""
        if self.mission and self.mission.get("trigger"):
            return self.mission["trigger"]
        return "evidence" if self.telemetry.get("evidence") else "si"

    def outcome(self) -> str | None:
        """delivered | broken | stopped once the current episode ended, else None."""
        for event in reversed(self.events):
            if event["kind"] in ("delivered", "broken", "stopped"):
                return event["kind"]
            if event["kind"] == "started":
                return None
        return None

    def line_json(self) -> dict:
        """The overview line without its clocks: what decides whether the line changed."""
        t = self.telemetry
        return {"vehicle": self.name, "alive": self.alive, "link": self.link, "step": t.get("step"),
                "hits": t.get("hits"), "breaking_hits": (self.mission or {}).get("breaking_hits"), **self.summary,
                "assessment": {k: self.assessment.get(k) for k in ("step", "trigger", "time", "chosen")},
                "assessments": len(self.history), "outcome": self.outcome(), "missed": self.missed}

    def summary_json(self) -> dict:
        """The vehicle's line of the fleet overview (the SSE `summary` event's data)."""
        return {**self.line_json(), "feed_time": self.feed_time, "received": self.received, "sent": time.time()}

    def to_json(self) -> dict:
        mission = self.mission or {}
        return {"vehicle": self.name, "alive": self.alive, "link": self.link,
                "mission": self.mission, "mission_source": self.mission_source,
                "threshold": mission.get("si_threshold") or None, "trigger": self.trigger(),
                "telemetry": self.telemetry, "path": list(self.path), "goals": self.goals,
                "assessment": self.assessment, "history": list(self.history), "events": list(self.events),
                "belief": self.belief, "story": self.story.to_json(), **self.summary, "missed": self.missed,
                "feed_time": self.feed_time, "received": self.received, "sent": time.time()}


class Fleet:
    """Every vehicle seen, thread-safe; `default_mission` (from `--spec`) fills vehicles whose
    feed carries no `mission` message."""

    FOLDS = {"telemetry": "telemetry_fold", "assessment": "assessment_fold", "event": "event_fold",
             "mission": "mission_fold", "belief": "belief_fold", fs.STATUS: "status_fold"}

    def __init__(self, default_mission: dict | None = None, max_vehicles: int = MAX_VEHICLES):
        self.default_mission = default_mission
        self.max_vehicles = max_vehicles
        self.vehicles: dict[str, Vehicle] = {}
        self.evicted = 0  # vehicles forgotten to make room (the gone first, else the longest silent)
        self.refused = 0  # messages not taken: a vehicle id empty or over MAX_ID_LEN
        self._lock = threading.Lock()

    def _evict(self) -> None:
        victim = min(self.vehicles.values(), key=lambda v: (v.alive is not False, v.received or 0.0))
        del self.vehicles[victim.name]
        self.evicted += 1

    def fold(self, message: Message) -> dict | None:
        """Fold one message; the vehicle's new state when the page should redraw it, else None."""
        change = self.update(message)
        if change is None:
            return None
        with self._lock:
            return change[0].to_json()

    def update(self, message: Message) -> tuple[Vehicle, bool] | None:
        """Fold one message; (the vehicle, whether its overview line changed) when the page should
        redraw it, else None. Read the vehicle's JSON through `state()` / `line()` (under the lock)."""
        if not isinstance(message.vehicle, str) or not 0 < len(message.vehicle) <= MAX_ID_LEN:
            self.refused += 1
            return None
        with self._lock:
            vehicle = self.vehicles.get(message.vehicle)
            new = vehicle is None
            if new:
                while len(self.vehicles) >= self.max_vehicles:
                    self._evict()
                vehicle = self.vehicles[message.vehicle] = Vehicle(
                    message.vehicle, self.default_mission, "spec" if self.default_mission else None)
            vehicle.now = read_number(message.received)
            missed = message.missed
            counted = isinstance(missed, int) and not isinstance(missed, bool) and missed >= 0
            missed_changed = counted and missed != vehicle.missed
            if missed_changed:
                vehicle.missed = missed
            if message.channel == fs.ALIVE:
                changed = vehicle.alive != bool(message.alive)
                vehicle.alive = bool(message.alive)
            elif message.channel in self.FOLDS and isinstance(message.payload, Mapping):
                try:
                    changed = getattr(vehicle, self.FOLDS[message.channel])(message.payload)
                except Exception:  # a payload shaped like nothing we know: keep what we had
                    changed = False
                feed_time = read_number(message.payload.get("time"))
                if changed and message.channel != fs.STATUS and feed_time is not None:
                    vehicle.feed_time = feed_time
            else:
                changed = False
            vehicle.received = message.received
            if not (changed or new or missed_changed):
                return None
            line = vehicle.line_json()
            line_changed, vehicle._line = line != vehicle._line, line
            return vehicle, line_changed

    def state(self, vehicle: Vehicle) -> dict:
        with self._lock:
            return vehicle.to_json()

    def line(self, vehicle: Vehicle) -> dict:
        with self._lock:
            return vehicle.summary_json()

    def __len__(self) -> int:
        return len(self.vehicles)

    def snapshot(self, wants=None) -> list[dict]:
        """Every vehicle's whole state, or only of those `wants(name)` is true for."""
        with self._lock:
            return [self.vehicles[name].to_json() for name in sorted(self.vehicles) if wants is None or wants(name)]

    def summaries(self) -> list[dict]:
        """Every vehicle's overview line."""
        with self._lock:
            return [self.vehicles[name].summary_json() for name in sorted(self.vehicles)]
