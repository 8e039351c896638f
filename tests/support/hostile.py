"""A hostile sender on the companion's port: forged ETGOA frames and seeded random datagrams.

Forgeries follow the vehicle (fed its real frames through `observe`, e.g. a UdpProxy tap):
a REACHED or BROKEN frame for the next step, or five frames of earlier steps with newer
clocks, all as system 1 component 1 (an unsigned link cannot tell them from the vehicle's).
Noise is random bytes, and valid-CRC messages of random etgoa-dialect classes with random fields.
"""
from __future__ import annotations

import random
import socket
import struct
import threading
import time

from etgoa_msgs.mavlink import etgoa as mav

F = mav
CLASSES = sorted((c for c in mav.mavlink_map.values()), key=lambda c: c.id)


def _value(rng: random.Random, t: str):
    if t in ("float", "double"):
        return rng.choice([rng.uniform(-1e6, 1e6), float("nan"), float("inf"), 3.4e38, 0.0, rng.random()])
    if t == "char":
        return bytes(rng.randrange(32, 127) for _ in range(1))
    bits = {"int8_t": 8, "uint8_t": 8, "int16_t": 16, "uint16_t": 16, "int32_t": 32, "uint32_t": 32,
            "int64_t": 64, "uint64_t": 64}.get(t, 8)
    if t.startswith("u") or t == "uint8_t_mavlink_version":
        return rng.randrange(0, 1 << bits)
    return rng.randrange(-(1 << (bits - 1)), 1 << (bits - 1))


def random_message(rng: random.Random):
    """A message of a random dialect class with random fields (None when the class cannot take them)."""
    cls = rng.choice(CLASSES)
    args = []
    for name in cls.fieldnames:
        t = cls.fieldtypes[cls.fieldnames.index(name)]
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)] if name in cls.ordered_fieldnames else 0
        if t == "char":
            args.append(bytes(rng.randrange(32, 127) for _ in range(max(n, 1))))
        elif n:
            args.append([_value(rng, t) for _ in range(n)])
        else:
            args.append(_value(rng, t))
    try:
        return cls(*args)
    except (TypeError, ValueError, struct.error):
        return None


class Hostile:
    def __init__(self, companion_port: int, seed: int = 0, goals=()):
        self.rng = random.Random(seed)
        self.goals = [(float(x), float(y)) for x, y in goals]  # cells a forged REACHED claims to be at
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", companion_port)
        self.enc = mav.MAVLink(None, 1, 1)  # spoofing the vehicle: system 1, the autopilot
        self.parser = mav.MAVLink(None, 255, 0)
        self.parser.robust_parsing = True
        self.last = None  # the vehicle's latest ETGOA_SENSOR
        self.tap_errors: list[str] = []
        self.sent = {"forged": 0, "bytes": 0, "messages": 0}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def observe(self, data: bytes) -> None:
        try:
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() == "ETGOA_SENSOR":
                    self.last = m
        except Exception as e:  # noqa: BLE001  (whatever the tap sees, the proxy goes on)
            self.tap_errors.append(repr(e))

    def send(self, msg, src=(1, 1)) -> None:
        self.enc.srcSystem, self.enc.srcComponent = src
        try:
            self.sock.sendto(msg.pack(self.enc, force_mavlink1=False), self.target)
        except (OSError, struct.error, TypeError, ValueError):
            return
        self.enc.seq = (self.enc.seq + 1) % 256

    def forge(self) -> None:
        """One round of forgeries against the vehicle's latest frame."""
        s = self.last
        if s is None:
            return
        nxt, ms, lock = s.step + 1, s.time_boot_ms, F.ETGOA_SENSOR_FLAGS_LOCKSTEP | F.ETGOA_SENSOR_FLAGS_ARMED
        self.send(mav.MAVLink_etgoa_sensor_message(ms + 1, nxt, s.x, s.y, 0, 0, s.hits, 0,
                                                   lock | F.ETGOA_SENSOR_FLAGS_REACHED, s.goal))
        self.send(mav.MAVLink_etgoa_sensor_message(ms + 1, nxt, s.x, s.y, 0, 0, 0, 0,
                                                   lock | F.ETGOA_SENSOR_FLAGS_BROKEN, s.goal))
        self.send(mav.MAVLink_etgoa_sensor_message(ms + 1, nxt, s.x, s.y, 0, 0, 5, 0,
                                                   lock | F.ETGOA_SENSOR_FLAGS_BROKEN | F.ETGOA_SENSOR_FLAGS_CRATER_HIT,
                                                   s.goal))
        for k in range(5):
            self.send(mav.MAVLink_etgoa_sensor_message(ms + 1000 * (k + 1), max(0, s.step - 5 + k), s.x, s.y, 0, 0,
                                                       0, 0, lock, -1))
        for i, (gx, gy) in enumerate(self.goals):  # REACHED where a goal is: the position alone proves nothing
            self.send(mav.MAVLink_etgoa_sensor_message(ms + 1, nxt, gx, gy, 0, 0, s.hits, 0,
                                                       lock | F.ETGOA_SENSOR_FLAGS_REACHED, i))
        self.sent["forged"] += 8 + len(self.goals)

    def noise(self) -> None:
        """One random datagram: 70 % random bytes, 30 % a valid-CRC random message."""
        rng = self.rng
        if rng.random() < 0.7:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            if rng.random() < 0.5:
                data = bytes([0xFD]) + data  # a MAVLink 2 magic byte, so the framer has to look
            try:
                self.sock.sendto(data, self.target)
            except OSError:
                pass
            self.sent["bytes"] += 1
            return
        m = random_message(rng)
        if m is not None:
            self.send(m, (1, 1) if rng.random() < 0.5 else (rng.randrange(256), rng.randrange(256)))
            self.sent["messages"] += 1

    def start(self, what, count: int, rate_hz: float) -> None:
        """Call `what` `count` times at `rate_hz`, in a thread, once the vehicle's first frame is seen.

        On a schedule (call i at start + i / rate_hz), not a sleep after each call: on a loaded
        machine the calls themselves take time, and sleeping a full period after each fell behind
        (2,809 of 3,000 sent before a 5 s episode ended, at load 17)."""
        def run():
            while self.last is None and not self._stop.is_set():
                time.sleep(0.01)
            t0 = time.monotonic()
            for i in range(count):
                if self._stop.wait(max(0.0, t0 + (i + 1) / rate_hz - time.monotonic())):
                    return
                what()
        t = threading.Thread(target=run, daemon=True)
        t.start()
        self._threads.append(t)

    def join(self, timeout: float) -> None:
        for t in self._threads:
            t.join(timeout)

    def close(self) -> None:
        self._stop.set()
        self.join(2)
        self.sock.close()


class CountForger:
    """A man in the middle on an unsigned link: every `every`-th ETGOA_SENSOR it passes on claims
    `craters` craters and `dust` dust zones in view, re-packed under the vehicle's own header."""

    def __init__(self, craters: int = 65535, dust: int = 65535, every: int = 3):
        self.craters, self.dust, self.every = craters, dust, every
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.seen = self.forged = 0

    def __call__(self, data: bytes) -> bytes:
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001  (not ours to judge: pass it on as it came)
            return data
        if len(msgs) != 1 or msgs[0].get_type() != "ETGOA_SENSOR":
            return data
        s = msgs[0]
        self.seen += 1
        if self.seen % self.every:
            return data
        self.forged += 1
        out = mav.MAVLink_etgoa_sensor_message(s.time_boot_ms, s.step, s.x, s.y, self.craters, self.dust, s.hits,
                                               s.n_detections, s.flags, s.goal)
        m = mav.MAVLink(None, s.get_srcSystem(), s.get_srcComponent())
        m.seq = s.get_seq()
        return out.pack(m)


class AckDropper:
    """Drops the vehicle's COMMAND_ACKs to `command` numbered `first` .. `first + n - 1` (1-based):
    a radio that loses exactly the answers one exchange waits for, so it fails after the vehicle
    has done what was asked."""

    def __init__(self, command: int, first: int, n: int):
        self.command, self.first, self.n = command, first, n
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.seen = self.dropped = 0

    def __call__(self, data: bytes) -> bytes | None:
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001  (not ours to judge: pass it on as it came)
            return data
        if len(msgs) != 1 or msgs[0].get_type() != "COMMAND_ACK" or msgs[0].command != self.command:
            return data
        self.seen += 1
        if self.first <= self.seen < self.first + self.n:
            self.dropped += 1
            return None
        return data
