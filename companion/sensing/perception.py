"""Sensing from a perception process over zenoh: it publishes detections, the companion reads the latest.

Key `<prefix>/<vehicle-id>/detections` (docs/feed.md, "Detections in"). Payload, JSON:

    {"schema": "etgoa.detections/1", "stamp": 1765850000.1, "step": 12,
     "hazards": [{"kind": "crater", "x": 12.5, "y": 20.0, "r": 2.0}, ...]}

x, y, r in cells of the spec's grid; `stamp` (seconds, optional) and `step` (optional) say when
it was seen; `in_dust` (optional bool) overrides the dust test from the reported hazards. The
reading at a step is the latest accepted message: its hazards are the view, whatever position
the perception process saw them from (it is the sensor). A payload that is not this schema, too
large, or has a bad entry is dropped whole and counted (`dropped`); nothing raises into zenoh.
Before the first message the reading is empty (counted in `empty_reads`).
"""
from __future__ import annotations

import json
import logging
import threading

from companion.sensing import Reading, Sensing, counts, hazard_entry
from mission_specs import Hazard

log = logging.getLogger("etgoa.companion")
SCHEMA = "etgoa.detections/1"
LEAF = "detections"
MAX_PAYLOAD = 64 * 1024  # bytes: 256 hazards of ~60 bytes, with room
MAX_HAZARDS = 256  # as ETGOA frames (companion.live.plausibility.MAX_DETECTIONS)


def parse(payload: bytes, width: int, height: int) -> tuple[tuple[Hazard, ...], bool | None]:
    """(hazards, in_dust or None) of one payload; raises ValueError saying why it is refused."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"{len(payload)} bytes > {MAX_PAYLOAD}")
    try:
        doc = json.loads(payload)
    except (ValueError, RecursionError) as e:
        raise ValueError(f"not JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ValueError(f"not {SCHEMA}")
    items = doc.get("hazards")
    if not isinstance(items, list) or len(items) > MAX_HAZARDS:
        raise ValueError(f"`hazards` must be a list of at most {MAX_HAZARDS}")
    out = tuple(Hazard(*hazard_entry(i, h, width, height)) for i, h in enumerate(items))
    in_dust = doc.get("in_dust")
    if in_dust is not None and not isinstance(in_dust, bool):
        raise ValueError("in_dust must be true or false")
    return out, in_dust


class PerceptionSensing(Sensing):
    name = "zenoh"

    def __init__(self, config, view, vehicle_id: str, prefix: str = "etgoa"):
        from etgoa_msgs.feed_schema import key
        from etgoa_msgs.zenoh_config import open_session

        self.width, self.height = view.world.width, view.world.height
        self.key = key(prefix, vehicle_id, LEAF)
        self._lock = threading.Lock()
        self._latest: tuple[tuple[Hazard, ...], bool | None] | None = None
        self.received = self.dropped = self.empty_reads = 0
        self._session = open_session(config)
        self._sub = self._session.declare_subscriber(self.key, self._on_sample)

    def _on_sample(self, sample) -> None:
        try:
            got = parse(bytes(sample.payload.to_bytes()), self.width, self.height)
        except Exception as e:  # noqa: BLE001  (a zenoh callback must never raise: count and go on)
            with self._lock:
                self.dropped += 1
                n = self.dropped
            if n <= 3 or n % 100 == 0:  # a flood of garbage must not flood the log too
                log.warning("%s: payload dropped (%d so far): %s", self.key, n, e)
            return
        with self._lock:
            self._latest = got
            self.received += 1

    def read(self, step: int, x: float, y: float, frame=None) -> Reading:
        with self._lock:
            latest = self._latest
            if latest is None:
                self.empty_reads += 1
        if latest is None:
            return Reading((), 0, 0, False, False)
        r = counts(latest[0], x, y)
        if latest[1] is not None:
            r = Reading(r.detections, r.craters, r.dust, latest[1], r.crater_hit)
        return r

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception as e:  # noqa: BLE001  (a session already closed under us: closing is all that is left)
            log.debug("detections subscriber: %s", e)
        self._session.close()
