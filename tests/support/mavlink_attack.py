"""An attacker on loopback: forged (badly signed) and unsigned MAVLink frames with any identity.

The frames are well formed (valid CRC), so only the signature check can refuse them.
"""
from __future__ import annotations

import socket

from tests.support.sitl import mav

TS_MAX = (1 << 48) - 1  # the largest signing timestamp: a stream that records it is frozen for good
WRONG_KEY = bytes(range(32))


def forged(msg, link_id: int, sysid: int, compid: int, ts: int = TS_MAX, key: bytes = WRONG_KEY) -> bytes:
    """`msg` signed with the wrong key as stream (link_id, sysid, compid) at timestamp `ts`."""
    m = mav.MAVLink(None, sysid, compid)
    s = m.signing
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, link_id, ts
    return msg.pack(m)


def unsigned(msg, sysid: int, compid: int) -> bytes:
    return msg.pack(mav.MAVLink(None, sysid, compid))


def heartbeat(mav_type=mav.MAV_TYPE_GROUND_ROVER, armed: bool = False):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mav.MAVLink_heartbeat_message(mav_type, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 0, mav.MAV_STATE_ACTIVE, 3)


def every_stream(msg, sysid: int, compid: int) -> list[bytes]:
    """One forged frame at TS_MAX for every link id of (sysid, compid)."""
    return [forged(msg, link_id, sysid, compid) for link_id in range(256)]


class Attacker:
    """A UDP socket of its own (its own port): sends to `to`, and counts what comes back to it."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)

    def send(self, frames, to) -> None:
        for f in frames:
            self.sock.sendto(f, to)

    def received(self) -> int:
        n = 0
        while True:
            try:
                self.sock.recvfrom(65535)
            except BlockingIOError:
                return n
            n += 1

    def close(self) -> None:
        self.sock.close()
