"""`etgoa companion --service`: one process for the rover's life, across missions and link losses.

Each mission is one episode of `Companion` (a fresh one: an episode's state must not leak into
the next); the link, the feed and the warmed kernels are kept. After an episode ends the
service waits for the vehicle to start anew: ETGOA frames from a new boot (the step or boot
clock going back, or any frame after a lost link), or, on a vehicle without them, arming after
a disarm. A link that fails (no heartbeat within --wait, a transaction that dies) is closed and
reopened with exponential backoff, 1 s doubling to 60 s, forever unless --max-restarts N; a
restart that reaches the vehicle resets the backoff.
"""
from __future__ import annotations

import logging
import time

from companion.vehicle_link import AUTOPILOT_COMPID, LinkError

log = logging.getLogger("etgoa.companion")
BACKOFF_S = (1.0, 60.0)


def wait_next(link, last: tuple[int, int] | None, stop) -> bool:
    """Pump until the vehicle starts a new episode (True), or `stop()` (False)."""
    last_step, last_ms = last or (-1, -1)
    lost, disarmed = False, not link.vehicle.armed
    while not stop():
        rec = link.next_message(0.1)
        lost = lost or link.lost()
        if rec is None:
            continue
        m = rec.msg
        if m.get_srcComponent() != AUTOPILOT_COMPID:
            continue
        kind = m.get_type()
        if kind == "ETGOA_SENSOR" and (lost or m.step < last_step or m.time_boot_ms < last_ms):
            link.backlog.appendleft(rec)  # the new episode's first frame is the next companion's
            return True
        if kind == "HEARTBEAT":  # a vehicle without frames: a new mission is a new arming
            disarmed = disarmed or not link.vehicle.armed
            if disarmed and link.vehicle.armed:
                link.backlog.appendleft(rec)
                return True
    return False


def _sleep(seconds: float, stop) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not stop():
        time.sleep(0.1)


def serve(link, open_link, episode, stop, max_restarts: int | None) -> int:
    """Run `episode(link)` -> (rc, last) mission after mission; `open_link()` makes a new link."""
    restarts, backoff, n = 0, BACKOFF_S[0], 0
    try:
        while not stop():
            try:
                rc, last = episode(link)
            except LinkError as e:
                rc, last = None, None
                log.warning("link failed: %s", e)
            if stop():
                return 0
            if rc == 2:  # a wrong vehicle or setting: retrying would not mend it
                return 2
            if rc is not None:
                n += 1
                backoff = BACKOFF_S[0]
                log.info("episode %d over; waiting for the vehicle's next", n)
                if not wait_next(link, last, stop):
                    return 0
                continue
            restarts += 1
            if max_restarts is not None and restarts > max_restarts:
                log.error("giving up after %d restarts (--max-restarts %d)", restarts - 1, max_restarts)
                return 1
            log.warning("reconnecting in %.0f s (restart %d%s)", backoff, restarts,
                        f" of {max_restarts}" if max_restarts is not None else "")
            _sleep(backoff, stop)
            backoff = min(BACKOFF_S[1], backoff * 2)
            link.close()
            while not stop():
                try:
                    link = open_link()
                    break
                except (ValueError, OSError) as e:  # a serial device unplugged, a port taken
                    log.warning("reopening the link: %s", e)
                    _sleep(backoff, stop)
        return 0
    finally:
        link.close()
