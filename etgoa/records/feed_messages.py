"""Each feed message once, whether it came live or inside a `status` reply.

A late joiner (the recorder before the companion's first put reached it, the Foxglove bridge
started mid-mission) learns the latest mission, belief, assessment, telemetry and events from
the status reply; these are the very messages published, so they are known by (vehicle,
channel, seq) and passed on only if not seen yet.
"""
from __future__ import annotations

from typing import Iterator

from etgoa_msgs import feed_schema as fs
from etgoa.records.mcap_format import FEED_CHANNELS

EMBEDDED = ("mission", "belief", "assessment", "telemetry")


class FeedMessages:
    def __init__(self, limit: int = 1 << 20):
        self._seen: set[tuple[str, str, int]] = set()
        self.limit = limit  # a hostile feed must not grow this without end: forget all, repeat a few

    def of(self, message) -> Iterator[tuple[str, str, dict, float]]:
        """(vehicle, channel, payload, received unix s) of the feed messages a ground-station
        `Message` carries, new ones only."""
        if message.payload is None:
            return
        if message.channel == fs.STATUS:
            status = message.payload
            embedded = [(c, status.get(c)) for c in EMBEDDED]
            embedded += [("event", e) for e in status.get("events") or ()]
            for channel, payload in embedded:
                if isinstance(payload, dict) and self._new(message.vehicle, channel, payload):
                    sent = payload.get("time")
                    yield message.vehicle, channel, payload, sent if isinstance(sent, float) else message.received
        elif message.channel in FEED_CHANNELS and self._new(message.vehicle, message.channel, message.payload):
            yield message.vehicle, message.channel, message.payload, message.received

    def _new(self, vehicle: str, channel: str, payload: dict) -> bool:
        seq = payload.get("seq")
        if not isinstance(seq, int) or isinstance(seq, bool):
            return True
        key = (vehicle, channel, seq)
        if key in self._seen:
            return False
        if len(self._seen) >= self.limit:
            self._seen.clear()
        self._seen.add(key)
        return True
