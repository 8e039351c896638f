"""One MAVLink frame -> its pymavlink message, as `MAVLink.decode` makes it, at a fraction of the cost.

pymavlink's `decode` works out, for every frame, what is the same for every frame of a message
id: the CRC_EXTRA byte, which unpacked values are arrays, where each field sits, which are
strings; it slices the buffer several times and builds a CRC object. A plan per message id,
made the first time the id is seen, keeps those answers, and the frame is read in place
(`unpack_from`). The checks and the result are pymavlink's: the same exceptions for a bad
prefix, length or CRC, `MAVLink_unknown` for an id the dialect lacks (before any CRC check,
as pymavlink does), the message built by its own class, with the same `_header`, `_msgbuf`,
`_payload` and `_crc` (tests/etgoa_msgs/test_frame_decode.py compares both over every message
of the dialect and over mangled frames).

No signing here: the links verify signatures themselves (etgoa_msgs.mavlink.signing), and
their pymavlink decoder never holds a key, so its decode never judged one either.
"""
from __future__ import annotations

import struct

from etgoa_msgs.mavlink import etgoa as dialect

_V1, _V2 = dialect.PROTOCOL_MARKER_V1, dialect.PROTOCOL_MARKER_V2
_HEADER_V2 = struct.Struct("<cBBBBBBHB")
_HEADER_V1 = struct.Struct("<cBBBBB")
_CRC = struct.Struct("<H")
_SIGNED = dialect.MAVLINK_IFLAG_SIGNED
_SIG_LEN = dialect.MAVLINK_SIGNATURE_BLOCK_LEN
MAVError = dialect.MAVError
try:
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx  # what pymavlink's x25crc uses when it is there
except ImportError:  # pragma: no cover - pymavlink's pure-Python CRC then
    _mcrf4xx = None


def _crc(body, extra: bytes) -> int:
    if _mcrf4xx is not None:
        return _mcrf4xx(extra, _mcrf4xx(body, 0xFFFF))
    c = dialect.x25crc(bytes(body))
    c.accumulate(extra)
    return c.crc


class _Plan:
    """What every frame of one message id shares."""

    __slots__ = ("cls", "extra", "unpacker", "size", "fields", "strings")

    def __init__(self, cls):
        self.cls = cls
        self.extra = bytes([cls.crc_extra])
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        lengths = cls.lengths
        starts = [sum(lengths[:i]) for i in range(len(lengths))]
        # per constructor argument: (index into the unpacked tuple, array length or 0 for a scalar)
        sample = cls.unpacker.unpack(bytes(self.size))
        self.fields = tuple((starts[o], 0 if lengths[o] == 1 or isinstance(sample[starts[o]], bytes)
                             else lengths[o]) for o in cls.orders)
        # arguments that are strings (char arrays): pymavlink cuts their trailing NULs
        self.strings = tuple(i for i, (tip, n) in enumerate(self.fields) if n == 0 and isinstance(sample[tip], bytes))

    def args(self, t: tuple) -> list:
        out = [t[tip] if n == 0 else list(t[tip:tip + n]) for tip, n in self.fields]
        for i in self.strings:
            out[i] = out[i].rstrip(b"\x00")
        return out


class FrameDecoder:
    """`decode(frame)` as pymavlink's `MAVLink.decode` on a decoder without a signing key."""

    def __init__(self, messages: dict | None = None):
        self.messages = dialect.mavlink_map if messages is None else messages
        self.plans: dict[int, _Plan] = {}

    def decode(self, msgbuf: bytearray):
        if msgbuf[0] != _V1:
            headerlen = 10
            try:
                magic, mlen, incompat, compat, seq, src, comp, id_low, id_high = _HEADER_V2.unpack_from(msgbuf)
            except struct.error as e:
                raise MAVError(f"Unable to unpack MAVLink header: {e}") from None
            msg_id = id_low | (id_high << 16)
        else:
            headerlen = 6
            try:
                magic, mlen, seq, src, comp, msg_id = _HEADER_V1.unpack_from(msgbuf)
            except struct.error as e:
                raise MAVError(f"Unable to unpack MAVLink header: {e}") from None
            incompat = compat = 0
        sig = _SIG_LEN if incompat & _SIGNED else 0
        if magic[0] != _V1 and magic[0] != _V2:
            raise MAVError(f"invalid MAVLink prefix '{hex(magic[0])}'")
        end = len(msgbuf) - 2 - sig
        if mlen != end - headerlen:
            raise MAVError(f"invalid MAVLink message length. Got {end - headerlen} expected {mlen}, "
                           f"msgId={msg_id} headerlen={headerlen}")
        plan = self.plans.get(msg_id)
        if plan is None:
            cls = self.messages.get(msg_id)
            if cls is None:
                return dialect.MAVLink_unknown(msg_id, msgbuf)
            plan = self.plans[msg_id] = _Plan(cls)
        crc = _CRC.unpack_from(msgbuf, end)[0]
        if crc != _crc(memoryview(msgbuf)[1:end], plan.extra) and not dialect.MAVLINK_IGNORE_CRC:
            raise MAVError(f"invalid MAVLink CRC in msgID {msg_id} 0x{crc:04x}")
        if mlen >= plan.size:
            t = plan.unpacker.unpack_from(msgbuf, headerlen)
        else:  # MAVLink 2 cuts trailing zero bytes of the payload: put them back
            t = plan.unpacker.unpack(bytes(msgbuf[headerlen:end]) + bytes(plan.size - mlen))
        try:
            m = plan.cls(*plan.args(t))
        except Exception as e:  # noqa: BLE001 - as pymavlink: whatever a constructor raises on odd values
            raise MAVError(f"Unable to instantiate MAVLink message of type {plan.cls} : {e}") from None
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:end]  # (sic: pymavlink's offset, for MAVLink 2 too)
        m._crc = crc
        m._header = dialect.MAVLink_header(msg_id, incompat, compat, mlen, seq, src, comp)
        return m
