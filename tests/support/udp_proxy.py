"""A seeded fault-injecting UDP proxy between a SITL (udpout to the proxy) and a companion (udpin).

Datagrams either way may be lost, duplicated, delayed and reordered, each by its own seeded
draw, so a run is reproducible in what the proxy decides (not in the kernel's timing). `tap`
sees every datagram the vehicle sends (before the faults), e.g. for a hostile sender that
needs the vehicle's current step; `rewrite` may replace it (a man in the middle on an unsigned
link), after the tap, or drop it (None: counted as `rewritten_out`). `cut` set is the radio out of range: nothing passes either way (counted).
"""
from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0  # P(a datagram is dropped)
    duplicate: float = 0.0  # P(a datagram is sent twice)
    reorder: float = 0.0  # P(a datagram is held back by an extra `reorder_s`, so later ones overtake it)
    delay_s: float = 0.0  # every datagram's latency
    reorder_s: float = 0.03


class UdpProxy:
    def __init__(self, companion_port: int, faults: Faults, seed: int = 0, tap=None, rewrite=None):
        self.faults, self.tap, self.rewrite = faults, tap, rewrite
        self.rng = random.Random(seed)
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.port = self.vehicle_side.getsockname()[1]  # give this to the SITL's --companion udpout
        self.companion_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.companion_side.bind(("127.0.0.1", 0))
        self.companion = ("127.0.0.1", companion_port)
        self.vehicle: tuple | None = None
        self.counts = {"in": 0, "lost": 0, "duplicated": 0, "reordered": 0, "cut": 0, "rewritten_out": 0}
        self.cut = threading.Event()
        self._queue: list = []  # (release time, n, socket, data, address)
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp-proxy", daemon=True)
        self._thread.start()

    def _schedule(self, sock, data: bytes, addr) -> None:
        f = self.faults
        self.counts["in"] += 1
        if self.cut.is_set():
            self.counts["cut"] += 1
            return
        if self.rng.random() < f.loss:
            self.counts["lost"] += 1
            return
        copies = 2 if self.rng.random() < f.duplicate else 1
        self.counts["duplicated"] += copies - 1
        for _ in range(copies):
            extra = f.reorder_s if self.rng.random() < f.reorder else 0.0
            self.counts["reordered"] += extra > 0
            self._n += 1
            heapq.heappush(self._queue, (time.monotonic() + f.delay_s + extra, self._n, sock, data, addr))

    def _run(self) -> None:
        socks = [self.vehicle_side, self.companion_side]
        while not self._stop.is_set():
            wait = 0.01 if not self._queue else max(0.0, min(0.01, self._queue[0][0] - time.monotonic()))
            try:
                ready, _, _ = select.select(socks, [], [], wait)
            except (OSError, ValueError):
                return
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.vehicle_side:
                    self.vehicle = addr
                    if self.tap:
                        self.tap(data)
                    if self.rewrite:
                        data = self.rewrite(data)
                        if data is None:
                            self.counts["rewritten_out"] += 1
                            continue
                    self._schedule(self.companion_side, data, self.companion)
                elif self.vehicle is not None:
                    self._schedule(self.vehicle_side, data, self.vehicle)
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, addr = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, addr)
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.vehicle_side.close()
        self.companion_side.close()
