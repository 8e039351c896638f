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

A client of a router checks at start that detections can reach it at all: a second session
opened from the same config (the same user) puts a probe on the key, and the companion waits
for it to come back through the router. An access-control config that does not let this user
subscribe to the key, or have puts on it sent to it, stops the probe as it would stop every
detection: that is logged at start as one ERROR line (docs/feed.md "Security"), where it would
otherwise only show as a mission that is never surprised.
"""
from __future__ import annotations

import json
import logging
import secrets
import threading
import time

from companion.sensing import Reading, Sensing, counts, hazard_entry
from etgoa_msgs.zenoh_config import open_session
from mission_specs import Hazard

log = logging.getLogger("etgoa.companion")
SCHEMA = "etgoa.detections/1"
LEAF = "detections"
MAX_PAYLOAD = 64 * 1024  # bytes: 256 hazards of ~60 bytes, with room
MAX_HAZARDS = 256  # as ETGOA frames (companion.live.plausibility.MAX_DETECTIONS)
PROBE_SCHEMA = "etgoa.probe/1"  # not detections: any other reader of the key drops it
PROBE_WAIT_S = 3.0  # a router answers in milliseconds; the subscription needs a moment to reach it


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
        self.width, self.height = view.world.width, view.world.height
        self.key = key(prefix, vehicle_id, LEAF)
        self._lock = threading.Lock()
        self._latest: tuple[tuple[Hazard, ...], bool | None] | None = None
        self.received = self.dropped = self.empty_reads = 0
        self._probe = json.dumps({"schema": PROBE_SCHEMA, "nonce": secrets.token_hex(8)}).encode()
        self._probe_back = threading.Event()
        self._session = open_session(config)
        self._sub = self._session.declare_subscriber(self.key, self._on_sample)
        self.reachable = self._probe_through_router(config)

    def _probe_through_router(self, config) -> bool | None:
        """True/False: a put on the key from this user came back through the router, or not; None:
        not a client of a router (a peer's second session would compete for its endpoints)."""
        try:
            mode = json.loads(config.get_json("mode"))
        except Exception:  # noqa: BLE001  (a config that does not say: zenoh's default is a peer)
            mode = "peer"
        if mode != "client":
            return None
        try:
            prober = open_session(config)
        except RuntimeError as e:
            log.warning("%s: no probe of the router (%s)", self.key, e)
            return None
        try:
            end = time.monotonic() + PROBE_WAIT_S
            while not self._probe_back.is_set() and time.monotonic() < end:
                prober.put(self.key, self._probe)
                self._probe_back.wait(0.25)
        finally:
            prober.close()
        if not self._probe_back.is_set():
            log.error("--sensing zenoh: a detection put on %s by this user does not come back through the "
                      "router within %.0f s: its access control must let this user declare a subscriber "
                      "(ingress) and receive put (egress) on that key, or no detection will ever arrive "
                      "(docs/feed.md, Security)", self.key, PROBE_WAIT_S)
            return False
        return True

    def _on_sample(self, sample) -> None:
        data = bytes(sample.payload.to_bytes())
        if data == self._probe:  # our start-up probe, back through the router
            self._probe_back.set()
            return
        try:
            got = parse(data, self.width, self.height)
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
