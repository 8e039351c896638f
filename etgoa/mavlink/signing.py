"""MAVLink 2 message signing for the vehicle's links (pymavlink's signing state, configured narrowly).

With a key, every frame the vehicle sends is signed, and a received frame counts only when
its signature verifies, except for the read-only messages in ALLOW_UNSIGNED. pymavlink
calls the allow-unsigned callback for badly signed frames too, so the list holds nothing
that changes the vehicle: commands, mission writes, parameter writes, lockstep
acknowledgements and forwarded text all need a good signature. Telemetry keeps flowing to
unsigned clients; they can watch and read, not steer.
"""
from __future__ import annotations

import math
import time

from etgoa.mavlink import etgoa as dialect

# Reads and link housekeeping only. Deliberately absent: COMMAND_*, MISSION_COUNT/ITEM*/
# CLEAR_ALL/SET_CURRENT/ACK, PARAM_SET, SET_MODE, SET_POSITION_TARGET_*, REQUEST_DATA_STREAM,
# STATUSTEXT, ETGOA_STEP_ACK.
ALLOW_UNSIGNED = frozenset({
    dialect.MAVLINK_MSG_ID_HEARTBEAT,
    dialect.MAVLINK_MSG_ID_RADIO_STATUS,
    dialect.MAVLINK_MSG_ID_TIMESYNC,
    dialect.MAVLINK_MSG_ID_SYSTEM_TIME,
    dialect.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    dialect.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    dialect.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    dialect.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
    dialect.MAVLINK_MSG_ID_MISSION_REQUEST,
})

REPORT_EVERY_S = 5.0  # at most one "rejected unsigned ..." STATUSTEXT per this period
SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z; signing timestamps count 10 us from here


def parse_key(text: str) -> bytes:
    """A 32-byte secret key from 64 hex digits (the form MAVProxy's `signing key` prints)."""
    t = text.strip().lower()
    if t.startswith("0x"):
        t = t[2:]
    try:
        key = bytes.fromhex(t)
    except ValueError:
        raise ValueError("signing key must be 64 hex digits (32 bytes)") from None
    if len(key) != 32:
        raise ValueError(f"signing key must be 32 bytes (64 hex digits), got {len(key)} bytes")
    return key


def timestamp_now(now: float | None = None) -> int:
    """Current signing timestamp (units of 10 microseconds since 2015-01-01)."""
    return int(((time.time() if now is None else now) - SIGNING_EPOCH) * 100_000)


def _allow_unsigned(mav, msg_id: int) -> bool:
    return msg_id in ALLOW_UNSIGNED


def enable(link, key: bytes, link_id: int) -> None:
    """Sign what `link` sends (with `link_id`) and verify what it receives."""
    now = timestamp_now()
    enc = link.encoder.signing
    enc.secret_key, enc.sign_outgoing, enc.link_id, enc.timestamp = key, True, link_id & 0xFF, now
    dec = link.decoder.signing
    dec.secret_key, dec.timestamp, dec.allow_unsigned_callback = key, now, _allow_unsigned
    link.signing_clock = timestamp_now


class Rejections:
    """Frames the links refused for their signature: counted at once, told at most every REPORT_EVERY_S.

    A flood of unsigned commands must not become a flood of STATUSTEXT, yet the count
    (SIM_SIG_REJECT, via on_count) stays exact.
    """

    def __init__(self, links, on_count, say):
        self.links = links
        self.on_count = on_count  # total -> None
        self.say = say  # text -> None
        self._told = 0
        self._told_at = -math.inf

    def poll(self, now: float) -> None:
        total = sum(l.stats.rx_rejected for l in self.links)
        if total != self._told:
            self.on_count(total)
            if now - self._told_at >= REPORT_EVERY_S:
                self._told_at = now
                self.say(f"Signing: rejected {total - self._told} unsigned/bad message(s)")
                self._told = total
