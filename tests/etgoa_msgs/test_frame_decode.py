"""The links' frame decoder gives what pymavlink's `MAVLink.decode` gives: every message of the
dialect, MAVLink 1 and 2, payloads cut short, signed frames, and mangled frames (the same refusals)."""
import math
import random
import struct

import pytest

from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.frame_decode import FrameDecoder


def _frame(cls, payload: bytes, v2: bool = True, signed: bool = False, seq: int = 7) -> bytearray:
    """A frame of `cls` around `payload` with a correct CRC (built by hand: no sender to trust)."""
    mid = cls.id
    if v2:
        header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0x01 if signed else 0, 0, seq, 42, 1,
                             mid & 0xFFFF, mid >> 16)
    else:
        header = struct.pack("<BBBBBB", 0xFE, len(payload), seq, 42, 1, mid)
    crc = mav.x25crc(header[1:] + payload)
    crc.accumulate(bytes([cls.crc_extra]))
    return bytearray(header + payload + struct.pack("<H", crc.crc) + (bytes(range(13)) if signed else b""))


def _same(a, b) -> bool:
    """Both decoded alike: class, every attribute (NaN equal to NaN), header fields."""
    if type(a) is not type(b):
        return False
    va, vb = dict(vars(a)), dict(vars(b))
    ha, hb = va.pop("_header"), vb.pop("_header")
    if vars(ha) != vars(hb) or va.keys() != vb.keys():
        return False
    for k in va:
        x, y = va[k], vb[k]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if isinstance(x, list) and isinstance(y, list):
            if [repr(v) for v in x] != [repr(v) for v in y]:
                return False
        elif repr(x) != repr(y):
            return False
    return True


def _both(frame: bytearray):
    """(pymavlink's result or its exception type, ours or our exception type)."""
    out = []
    for decode in (mav.MAVLink(None, 1, 191).decode, FrameDecoder().decode):
        try:
            out.append(decode(bytearray(frame)))
        except Exception as e:  # noqa: BLE001 - what each raises is the comparison
            out.append(type(e))
    return out


MESSAGES = sorted(mav.mavlink_map.values(), key=lambda c: c.id)


@pytest.mark.parametrize("cls", MESSAGES, ids=lambda c: c.msgname)
def test_every_message_of_the_dialect_decodes_as_pymavlink_decodes_it(cls):
    rnd = random.Random(cls.id)
    size = cls.unpacker.size
    for case in range(6):
        payload = bytes(rnd.randrange(256) for _ in range(size))
        if case == 1:
            payload = payload[:max(1, size // 2)]  # MAVLink 2 cuts trailing zeros: the rest is zero
        if case == 2:
            payload = bytes(size)
        v2, signed = case != 3, case == 4
        if not v2 and (cls.id > 255 or size > 255):
            continue
        if case == 5:  # strings of every length, NULs inside
            payload = bytes(rnd.choice((0, 0, 65, 66)) for _ in range(size))
        ours, theirs = _both(_frame(cls, payload, v2=v2, signed=signed))[::-1]
        assert not isinstance(theirs, type), f"pymavlink refused case {case}: {theirs}"
        assert _same(theirs, ours), (case, vars(theirs), vars(ours))


def test_mangled_frames_are_refused_or_accepted_alike():
    rnd = random.Random(19)
    good = [_frame(cls, bytes(rnd.randrange(256) for _ in range(cls.unpacker.size))) for cls in MESSAGES[:80]]
    good.append(bytearray([0xFD, 2, 0, 0, 0, 255, 190, 0x10, 0x27, 0x00, 1, 2, 0, 0]))  # an id nobody knows
    for n in range(3000):
        f = bytearray(rnd.choice(good))
        how = n % 4
        if how == 0:
            f[rnd.randrange(len(f))] ^= 1 << rnd.randrange(8)
        elif how == 1:
            del f[rnd.randrange(1, len(f)):]
        elif how == 2:
            f.insert(rnd.randrange(1, len(f)), rnd.randrange(256))
        else:
            f[1] = rnd.randrange(256)
        theirs, ours = _both(f)
        if isinstance(theirs, type):
            assert ours is mav.MAVError and theirs is mav.MAVError, (bytes(f).hex(), theirs, ours)
        else:
            assert _same(theirs, ours), bytes(f).hex()


def test_a_wrong_crc_extra_is_caught():
    """The check is real: a frame whose CRC was made with another message's CRC_EXTRA is refused."""
    cls = mav.MAVLink_heartbeat_message
    payload = bytes(cls.unpacker.size)
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 1, 1, cls.id, 0)
    crc = mav.x25crc(header[1:] + payload)
    crc.accumulate(bytes([(cls.crc_extra + 1) % 256]))
    with pytest.raises(mav.MAVError, match="CRC"):
        FrameDecoder().decode(bytearray(header + payload + struct.pack("<H", crc.crc)))
