"""Garbage: random bytes, mutated frames and well-formed messages with hostile fields, by the ten thousand."""
import math
import random
import re
import time

import pytest

from tests.support import DEMO
from tests.support.sitl import mav

pytestmark = pytest.mark.integration


def random_value(rng, ftype, length):
    if ftype == "char":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(length + 1)))
    if ftype in ("float", "double"):
        one = lambda: rng.choice([math.nan, math.inf, -math.inf, 3.4e38, -1e-45, 0.0, rng.uniform(-1e7, 1e7)])  # noqa: E731
    else:
        bits = int(re.sub(r"\D", "", ftype))
        signed = not ftype.startswith("u")
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
        one = lambda: rng.choice([lo, hi, 0, 1, rng.randint(lo, hi)])  # noqa: E731
    return [one() for _ in range(length)] if length else one()


def random_message(rng):
    cls = rng.choice(list(mav.mavlink_map.values()))
    args = []
    for i, name in enumerate(cls.fieldnames):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        args.append(random_value(rng, cls.fieldtypes[i], length))
    return cls(*args)


def mutate(rng, frame: bytes) -> bytes:
    b = bytearray(frame)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(4)
        if op == 0 and b:
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        elif op == 1:
            del b[rng.randrange(len(b) + 1):]
        elif op == 2:
            b += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        elif b:
            b[rng.randrange(min(3, len(b)))] = rng.choice([0xFD, 0xFE, 0x00, 0xFF])
    return bytes(b)


def test_garbage_leaves_it_running_answering_and_stepping(sitl):
    s = sitl(DEMO, "--speedup", 20)
    gcs, comp = s.gcs, s.companion
    assert gcs.arm().result == 0
    step_before = gcs.wait("ETGOA_SENSOR", lambda m: m.step > 0).step
    rng = random.Random(1234)
    valid = [m.pack(gcs.mav) for m in (
        mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
        mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_mission_item_int_message(1, 1, 1, 6, 16, 0, 1, 0, 0, 0, 0, 400150000, -1052705000, 0, 0),
        mav.MAVLink_param_set_message(1, 1, b"SIM_SPEEDUP", 0, 9),
        mav.MAVLink_etgoa_step_ack_message(1, 1, 3),
        mav.MAVLink_statustext_message(6, b"x" * 50, 1, 0),
    )]
    sent = 0
    t0 = time.monotonic()
    for burst in range(40):
        for _ in range(1000):
            kind = rng.randrange(3)
            if kind == 0:  # random bytes, sometimes starting like a frame
                head = bytes([rng.choice([0xFD, 0xFE, rng.randrange(256)])])
                data = head + bytes(rng.randrange(256) for _ in range(rng.randrange(300)))
            elif kind == 1:  # a valid frame, mutated
                data = mutate(rng, rng.choice(valid))
            else:  # well-formed (CRC-valid), any message id, hostile field values, sent to nobody in particular
                msg = random_message(rng)
                if hasattr(msg, "target_system") and msg.target_system == 1:
                    msg.target_system = 77  # steering commands are not garbage; parsing and routing them is
                try:
                    data = msg.pack(gcs.mav)
                except Exception:
                    continue
            (gcs if burst % 2 else comp).send_raw(data)
            sent += 1
        gcs.pump(0.005)  # keep our own sockets drained (the vehicle forwards what parses)
        comp.pump(0.0)
    assert sent >= 35_000
    flood_s = time.monotonic() - t0
    # still alive, still answering, still stepping
    assert s.alive()
    gcs.flush()
    assert gcs.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    assert comp.param_get("SIM_BREAK_HITS").param_value == 5
    gcs.wait("HEARTBEAT")
    step_after = gcs.wait("ETGOA_SENSOR", timeout=3).step
    assert step_after > step_before + 5, (step_before, step_after, flood_s)
    s.stop()
    summary = s.output().splitlines()[-1]
    bad = sum(int(n) for n in re.findall(r"bad (\d+)", summary))
    unknown_or_rx = sum(int(n) for n in re.findall(r"rx (\d+)", summary))
    assert bad > 5_000 and unknown_or_rx > 5_000, summary  # the garbage did reach it
    assert "handler errors 0" in summary, summary
