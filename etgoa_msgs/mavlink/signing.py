"""MAVLink 2 message signing for a vehicle's links: one verified signing state per vehicle.

pymavlink's generated `check_signature` records a stream's timestamp before it compares
the signature, so one forged frame carrying a real stream's (link id, system, component)
and timestamp 2^48-1 makes every later genuine frame of that stream "old". We therefore
never give pymavlink the key for receiving: the decoder only checks framing and CRC, and
`SigningState.admit` verifies the signature first and changes nothing unless it holds.

One `SigningState` serves every link of a vehicle (the SITL's GCS and onboard links, the
companion's one link), so a frame captured on one link cannot be replayed on another. A
stream heard for the first time must be newer than the state's start (the wall clock when
the process started), so frames captured in an earlier run are refused after a restart
without keeping files; our own timestamps come from the wall clock and never go back.

Unsigned frames: like ArduPilot, only RADIO_STATUS (a radio's own report, which cannot
sign) is accepted, and it never counts as authentic: it moves no reply address, teaches no
route and keeps no link alive. Everything else, HEARTBEAT included, must be signed.
"""
from __future__ import annotations

import hashlib
import hmac
import math
import time

from etgoa_msgs.mavlink import etgoa as dialect

ALLOW_UNSIGNED = frozenset({dialect.MAVLINK_MSG_ID_RADIO_STATUS})

REPORT_EVERY_S = 5.0  # at most one "rejected ..." report per this period
SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z; signing timestamps count 10 us from here
TIMESTAMP_MAX = (1 << 48) - 1  # 48 bits on the wire

# admit() verdicts
SIGNED, UNSIGNED_ALLOWED, REJECTED = "signed", "unsigned-allowed", "rejected"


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


def frame_identity(frame: bytes) -> tuple[int, int, int, bool]:
    """(message id, system, component, signed?) of a complete MAVLink 1 or 2 frame."""
    if frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16, frame[5], frame[6], bool(frame[2] & 0x01)
    return frame[5], frame[3], frame[4], False


class SigningState:
    """The key, the last accepted timestamp of every stream, and our own sending timestamp."""

    def __init__(self, key: bytes, wall=time.time):
        if len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        self.key = key
        self.wall = wall
        self.floor = timestamp_now(wall())  # a stream first heard must be newer than our start
        self.sent = self.floor  # the last timestamp we signed with
        self.streams: dict[tuple[int, int, int], int] = {}  # (link id, sys, comp) -> last accepted
        self.rejected = {"unsigned": 0, "bad signature": 0, "replayed or old": 0}

    def next_timestamp(self) -> int:
        """The timestamp for our next frame: the wall clock, but strictly after the last one."""
        self.sent = min(max(self.sent + 1, timestamp_now(self.wall())), TIMESTAMP_MAX)
        return self.sent

    def admit(self, frame: bytes) -> str:
        """SIGNED, UNSIGNED_ALLOWED or REJECTED for one CRC-valid frame; only SIGNED changes state."""
        msg_id, sysid, compid, signed = frame_identity(frame)
        if not signed:
            if msg_id in ALLOW_UNSIGNED:
                return UNSIGNED_ALLOWED
            self.rejected["unsigned"] += 1
            return REJECTED
        # the signature first: a forged frame must not touch the stream table
        expected = hashlib.sha256(self.key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(frame[-6:])):
            self.rejected["bad signature"] += 1
            return REJECTED
        stream = (frame[-13], sysid, compid)
        ts = int.from_bytes(frame[-12:-6], "little")
        if ts <= self.streams.get(stream, self.floor):
            self.rejected["replayed or old"] += 1
            return REJECTED
        self.streams[stream] = ts
        return SIGNED


def enable(link, state: SigningState, link_id: int) -> None:
    """Sign what `link` sends (with `link_id`) and verify what it receives against `state`."""
    enc = link.encoder.signing
    enc.secret_key, enc.sign_outgoing, enc.link_id, enc.timestamp = state.key, True, link_id & 0xFF, state.sent
    # the decoder keeps no key: pymavlink's own check mutates its stream table before verifying
    link.decoder.signing.secret_key = None
    link.signing = state


class Rejections:
    """Frames the links refused for their signature: counted at once, told at most every REPORT_EVERY_S.

    A flood of forged commands must not become a flood of STATUSTEXT or log lines, yet the
    count (SIM_SIG_REJECT, via on_count) stays exact.
    """

    def __init__(self, links, on_count, say):
        self.links = links
        self.on_count = on_count  # total -> None
        self.say = say  # text -> None
        self._counted = 0
        self._told = 0
        self._told_at = -math.inf

    def poll(self, now: float) -> None:
        total = sum(l.stats.rx_rejected for l in self.links)
        if total != self._counted:
            self._counted = total
            self.on_count(total)
        if total != self._told and now - self._told_at >= REPORT_EVERY_S:
            self._told_at = now
            self.say(f"Signing: rejected {total - self._told} unsigned/bad message(s)")
            self._told = total
