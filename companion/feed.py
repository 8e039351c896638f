"""The companion's zenoh feed: what it tells every ground station (docs/feed.md).

    feed = Feed(config, "rover1")           # keys under etgoa/rover1/
    feed.publish_telemetry({"step": 3, "x": 1, "y": 2, ...})
    feed.publish_assessment({...}); feed.publish_event("goal_changed", {"step": 3, "from": "A1", "to": "A2"})
    feed.close()

Publishing is a JSON encode and one zenoh put (drop on congestion): cheap enough for every
step. Nothing here raises into the caller because of the transport: a failed put is
logged once per channel and counted; if the session cannot be opened (a client whose router
is not up yet), the feed keeps its state, retries in the background and declares everything
once the session opens. The `status` queryable answers the latest state from that state.
"""
from __future__ import annotations

import atexit
import collections
import logging
import threading
import time
import weakref
from typing import Any, Mapping

import zenoh

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import open_session

log = logging.getLogger("etgoa.feed")

# One priority for every channel: zenoh keeps one queue per priority, so a single priority keeps
# a vehicle's messages in publication order across keys (an event never overtakes the telemetry
# published before it). Puts are not express: zenoh sends at once when the link is free and
# batches only under back-pressure, which on a busy CPU (the companion's rollouts) keeps a
# burst from overflowing the transmit queue; express puts (one batch each) were dropped by the
# hundred in the same conditions, for no latency gain on loopback (docs/feed.md, Measured).
_PRIORITY = zenoh.Priority.DATA

_open_feeds: "weakref.WeakSet[Feed]" = weakref.WeakSet()


def _close_open_feeds() -> None:
    """Close the feeds left open when the interpreter exits.

    zenoh-python runs a Python callback (the status queryable's) on a non-daemon thread of its
    own, which lives as long as the session: an unclosed feed would keep the interpreter
    waiting for it forever. `threading._register_atexit` hooks run before the interpreter joins
    non-daemon threads (plain `atexit` runs after, too late).
    """
    for feed in list(_open_feeds):
        feed.close()


try:
    threading._register_atexit(_close_open_feeds)  # type: ignore[attr-defined]
except (AttributeError, RuntimeError):  # another Python: at least close before teardown
    atexit.register(_close_open_feeds)


class Feed:
    """Publisher of one vehicle's assessment / telemetry / event messages, with a `status`
    queryable and a liveliness token, under `<prefix>/<vehicle_id>/` (prefix "etgoa").

    `config` is a zenoh.Config (the feed opens and owns the session) or an open
    zenoh.Session (shared: the feed declares on it and leaves it open at close()).
    """

    def __init__(self, config: zenoh.Config | zenoh.Session, vehicle_id: str, prefix: str | None = None,
                 *, events_kept: int = 20, retry_s: float = 1.0, info: Mapping[str, Any] | None = None):
        self.vehicle_id = fs.check_chunk(vehicle_id)
        self.prefix = fs.check_prefix(prefix or fs.DEFAULT_PREFIX)
        self.keys = {leaf: fs.key(self.prefix, vehicle_id, leaf)
                     for leaf in (*fs.CHANNELS, *fs.MAP_CHANNELS, fs.STATUS, fs.ALIVE)}
        self._config = None if isinstance(config, zenoh.Session) else config
        self._shared = config if isinstance(config, zenoh.Session) else None
        self._retry_s = retry_s
        self._lock = threading.RLock()  # guards the state below (re-entrant: local callbacks)
        self._last: dict[str, str | None] = {"assessment": None, "telemetry": None}
        self._last_msg: dict[str, Mapping | None] = {"assessment": None, "telemetry": None}
        self._events: collections.deque[str] = collections.deque(maxlen=events_kept)
        self._summary = fs.summary(None, None)
        self._info = dict(info or {})
        self._started = time.time()
        self.counts = {channel: 0 for channel in fs.CHANNELS}  # messages handed to zenoh
        self.failures = {channel: 0 for channel in fs.CHANNELS}  # puts that raised or had no session
        self.status_queries = 0
        self._seq = {channel: 0 for channel in fs.CHANNELS}  # per-channel message number, from 1
        # the map channels (mission, belief): latest text kept for `status`, counted apart so the
        # status reply's "counts" keeps its documented keys
        self._map_last: dict[str, str | None] = {channel: None for channel in fs.MAP_CHANNELS}
        self.map_counts = {channel: 0 for channel in fs.MAP_CHANNELS}
        self._seq.update({channel: 0 for channel in fs.MAP_CHANNELS})
        self._failing: set[str] = set()
        self._closed = threading.Event()
        self._session: zenoh.Session | None = None
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._entities: list = []
        self._retry_thread: threading.Thread | None = None
        _open_feeds.add(self)
        try:
            self._open()
        except Exception as exc:
            log.warning("zenoh feed %s: %s; retrying every %.1f s in the background",
                        self.prefix + "/" + vehicle_id, exc, retry_s)
            self._retry_thread = threading.Thread(target=self._retry, name=f"feed-{vehicle_id}-open",
                                                  daemon=True)
            self._retry_thread.start()

    # ---- publishing --------------------------------------------------------------------------

    def publish_assessment(self, payload: Mapping[str, Any]) -> bool:
        """Publish one assessment (docs/feed.md); True when handed to zenoh."""
        return self._publish("assessment", fs.envelope(self.vehicle_id, payload))

    def publish_telemetry(self, payload: Mapping[str, Any]) -> bool:
        """Publish one step's telemetry (docs/feed.md); True when handed to zenoh."""
        return self._publish("telemetry", fs.envelope(self.vehicle_id, payload))

    def publish_event(self, kind: str, payload: Mapping[str, Any] | None = None) -> bool:
        """Publish an event of `kind`; payload keys other than step/time go into `detail`."""
        return self._publish("event", fs.event_message(self.vehicle_id, kind, payload))

    def publish_mission(self, payload: Mapping[str, Any]) -> bool:
        """Publish the mission's geometry (`fs.mission_payload(view)`): once at start, again if it changes."""
        return self._publish_map("mission", fs.envelope(self.vehicle_id, payload))

    def publish_belief(self, payload: Mapping[str, Any]) -> bool:
        """Publish the believed hazard map (`fs.belief_payload(step, hazards)`) when it changed."""
        return self._publish_map("belief", fs.envelope(self.vehicle_id, payload))

    def _publish_map(self, channel: str, msg: dict) -> bool:
        with self._lock:
            msg["seq"] = self._seq[channel] = self._seq[channel] + 1
            text = self._map_last[channel] = fs.encode(msg)
            publisher = self._publishers.get(channel)
            if publisher is None:
                return False
            try:
                publisher.put(text)
            except Exception as exc:  # as _publish: never into the caller
                log.debug("zenoh feed: publishing %s failed: %s", self.keys[channel], exc)
                return False
            self.map_counts[channel] += 1
            return True

    def set_info(self, **fields: Any) -> None:
        """Static facts answered by `status` under "info" (spec, strategy, goals, ...)."""
        with self._lock:
            self._info.update(fields)

    def _publish(self, channel: str, msg: dict) -> bool:
        with self._lock:  # one at a time: seq order is publication order
            msg["seq"] = self._seq[channel] = self._seq[channel] + 1
            text = fs.encode(msg)
            if channel == "event":
                self._events.append(text)
            else:
                self._last[channel] = text
                if channel == "assessment":  # a private copy: the caller may reuse its dicts
                    self._last_msg["assessment"] = fs.decode(text)
                else:
                    self._last_msg["telemetry"] = {"goal": msg.get("goal"), "confidence": msg.get("confidence")}
                self._summary = fs.summary(self._last_msg["assessment"], self._last_msg["telemetry"])
            publisher = self._publishers.get(channel)
            if publisher is None:
                self.failures[channel] += 1
                return False
            try:
                publisher.put(text)
            except Exception as exc:
                self.failures[channel] += 1
                if channel not in self._failing:
                    self._failing.add(channel)
                    log.warning("zenoh feed: publishing %s failed (%s); further failures are counted, not logged",
                                self.keys[channel], exc)
                return False
            self.counts[channel] += 1
            if self._failing and channel in self._failing:
                self._failing.discard(channel)
                log.info("zenoh feed: publishing %s works again", self.keys[channel])
            return True

    # ---- the status queryable ----------------------------------------------------------------

    def status(self) -> dict:
        """The latest state, as the `status` queryable answers it (a fresh dict)."""
        return fs.decode(self.status_text()) or {}

    def status_text(self) -> str:
        with self._lock:
            head = {"schema": fs.SCHEMA, "vehicle": self.vehicle_id, "time": time.time(),
                    "started": self._started, **self._summary, "counts": dict(self.counts),
                    "info": dict(self._info)}
            assessment, telemetry = self._last["assessment"], self._last["telemetry"]
            events = list(self._events)
            maps = "".join(f',"{channel}":{text or "null"}' for channel, text in self._map_last.items())
        return (fs.encode(head)[:-1] + ',"assessment":' + (assessment or "null")
                + ',"telemetry":' + (telemetry or "null") + ',"events":[' + ",".join(events) + "]" + maps + "}")

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            with query:
                self.status_queries += 1
                query.reply(self.keys[fs.STATUS], self.status_text(), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # a querier that went away, a closing session
            log.debug("zenoh feed: status reply failed: %s", exc)

    # ---- session life ------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """True once the session is open and everything is declared."""
        return bool(self._publishers)

    def _open(self) -> None:
        session = self._shared or open_session(self._config)
        declared: list = []
        try:
            publishers = {}
            for channel in (*fs.CHANNELS, *fs.MAP_CHANNELS):
                publishers[channel] = session.declare_publisher(
                    self.keys[channel], encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=zenoh.CongestionControl.DROP, priority=_PRIORITY, express=False)
                declared.append(publishers[channel])
            declared.append(session.declare_queryable(self.keys[fs.STATUS], self._on_query, complete=True))
            declared.append(session.liveliness().declare_token(self.keys[fs.ALIVE]))
        except Exception:
            _undeclare(declared)
            if session is not self._shared:
                _close(session)
            raise
        with self._lock:
            if self._closed.is_set():  # closed while we were opening
                _undeclare(declared)
                if session is not self._shared:
                    _close(session)
                return
            self._session, self._entities = session, declared
            self._publishers = publishers

    def _retry(self) -> None:
        while not self._closed.wait(self._retry_s):
            try:
                self._open()
            except Exception as exc:
                log.debug("zenoh feed: still cannot open: %s", exc)
                continue
            log.info("zenoh feed %s/%s: session open", self.prefix, self.vehicle_id)
            return

    def close(self) -> None:
        """Withdraw the liveliness token, undeclare everything, close an owned session. Idempotent."""
        with self._lock:
            if self._closed.is_set():
                return
            self._closed.set()
            _open_feeds.discard(self)
            session, entities = self._session, self._entities
            self._publishers, self._entities, self._session = {}, [], None
        _undeclare(reversed(entities))  # token first
        if session is not None and session is not self._shared:
            _close(session)
        if self._retry_thread is not None:
            self._retry_thread.join(timeout=5)

    def __enter__(self) -> "Feed":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _undeclare(entities) -> None:
    for entity in entities:
        try:
            entity.undeclare()
        except Exception:
            pass


def _close(session: zenoh.Session) -> None:
    try:
        session.close()
    except Exception as exc:
        log.debug("zenoh feed: closing the session: %s", exc)
