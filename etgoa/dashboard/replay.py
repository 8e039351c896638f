"""A recorded run on the dashboard's page: the record's feed folded up to a chosen step.

`etgoa dashboard --replay DIR/run.mcap` serves the same page, which then shows a slider instead
of the live stream (docs/dashboard.md, "Replay"). The fold is the live one (`Fleet`), fed the
record's feed messages in file order with the recorder's log time as their receive time, so a
step on the slider shows what a dashboard watching the run live showed at that step.

`at(step)` folds every message before the first telemetry, assessment or event (of any vehicle)
of a later step: the companion publishes a step's event and assessment before its telemetry, so
step N shows the assessment made at N, and not the one made at N + 1. Folding
is cheap (tens of microseconds a message), so scrubbing forward continues from the last fold and
scrubbing back folds again from the start, and no state per step is kept: memory is the record's
messages and one fleet, whatever the length of the run.
"""
from __future__ import annotations

import bisect
import json
import threading
from pathlib import Path

from http import HTTPStatus

from etgoa_msgs import feed_schema as fs
from etgoa.dashboard.fleet import Fleet
from etgoa.dashboard.server import MAX_EVENT_BYTES, QUEUE_BYTES
from etgoa.feed_view import Message
from etgoa.records import mcap_format as fmt
from etgoa.records.mcap_reader import read_record

MAX_MESSAGES = 1_000_000  # feed messages of one record taken (a demo run has a few hundred)
MAX_REPLY_BYTES = QUEUE_BYTES  # one /api/replay answer: what one page's live queue may hold


class ReplayError(ValueError):
    """A record that holds nothing to replay (the message names the file)."""


class Replay:
    def __init__(self, path: str | Path, default_mission: dict | None = None):
        self.path = Path(path)
        contents = read_record(self.path)  # McapRecordError (one line naming the file) if it is not MCAP
        self.complete, self.error = contents.complete, contents.error
        # the feed messages as recorded bytes, decoded again when folded: a long record's dicts
        # would take several times the memory of its JSON
        self.messages: list[tuple[str, str, str, bytes, float]] = []  # topic, vehicle, channel, data, log s
        self.bad = 0  # messages that are not JSON objects: skipped, as the live fold skips them
        steps: list[tuple[int, str, object]] = []  # (index, channel, step) of the messages that have one
        for m in contents.messages:
            parts = fmt.feed_channel(m.topic)
            if parts is None:
                continue
            try:
                payload = m.json(str(self.path))
            except ValueError:
                payload = None
            if not isinstance(payload, dict):
                self.bad += 1
                continue
            if isinstance(payload.get("step"), int) and not isinstance(payload["step"], bool) \
                    and 0 <= payload["step"] < 10 ** 9:
                steps.append((len(self.messages), parts[1], payload["step"]))
            self.messages.append((m.topic, parts[0], parts[1], m.data, m.log_time_ns / 1e9))
            if len(self.messages) >= MAX_MESSAGES:
                break
        del contents

        def steps_of(channels):
            return [(i, s) for i, channel, s in steps if channel in channels]

        shown = steps_of(("telemetry",))
        if not shown:
            raise ReplayError(f"{self.path}: no telemetry in the record: nothing to replay")
        self.first_step = min(s for _, s in shown)
        self.last_step = max(s for _, s in shown)
        # where each step is first passed (a record holding a restarted episode: the first time)
        self._passed: list[tuple[int, int]] = []  # (step, index of the first message of a later step)
        high = -1
        for i, s in steps_of(("telemetry", "assessment", "event")):
            if s > high:
                self._passed.append((s, i))
                high = s
        self._keys = [s for s, _ in self._passed]
        self.default_mission = default_mission
        self.vehicles = sorted({m[1] for m in self.messages})
        self._lock = threading.Lock()
        self._fleet, self._folded = Fleet(default_mission), 0

    def cut(self, step: int) -> int:
        """Messages folded to show `step`: all before the first of a later step."""
        k = bisect.bisect_right(self._keys, step)
        return self._passed[k][1] if k < len(self._passed) else len(self.messages)

    def at(self, step: int) -> list[dict]:
        """Every vehicle's state as the page showed it at `step` (clamped to the record's steps)."""
        step = max(self.first_step, min(self.last_step, int(step)))
        end = self.cut(step)
        with self._lock:
            if end < self._folded:
                self._fleet, self._folded = Fleet(self.default_mission), 0
            for topic, vehicle, channel, data, t in self.messages[self._folded:end]:
                self._fleet.fold(Message(topic, vehicle, channel, json.loads(data), t))
            self._folded = end
            return self._fleet.snapshot()

    def describe(self) -> dict:
        return {"file": str(self.path), "first_step": self.first_step, "last_step": self.last_step,
                "vehicles": self.vehicles, "messages": len(self.messages), "complete": self.complete,
                "error": self.error}

    def route(self, query: dict) -> tuple[HTTPStatus, bytes, str]:
        """GET /api/replay?step=N: {"step", "replay", "vehicles"} at step N (the last without one)."""
        text = query.get("step")
        if text is None:
            step = self.last_step
        elif text.lstrip("-").isdigit() and len(text) <= 12:
            step = max(self.first_step, min(self.last_step, int(text)))
        else:
            return HTTPStatus.BAD_REQUEST, b"step must be an integer\n", "text/plain"
        shown, total, omitted = [], 0, 0
        for state in self.at(step):  # bounded as the live stream is: per vehicle, and in all
            size = len(fs.encode(state))
            if size > MAX_EVENT_BYTES or total + size > MAX_REPLY_BYTES:
                omitted += 1
                continue
            shown.append(state)
            total += size
        body = fs.encode({"step": step, "replay": self.describe(), "vehicles": shown, "omitted": omitted})
        return HTTPStatus.OK, body.encode(), "application/json"
