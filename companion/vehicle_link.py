"""The companion's MAVLink link to its vehicle: heartbeats as an onboard computer, a message
pump, request/response transactions, and link health.

The companion is component 191 (MAV_COMP_ID_ONBOARD_COMPUTER) of the vehicle's system, or
192-194 (the other onboard-computer ids) when the vehicle has more than one.
One thread: `poll()` drains the link (UDP, TCP or serial: etgoa_msgs.mavlink.open_link), sends the 1 Hz heartbeat when due and keeps the
vehicle's last heartbeat. A transaction (`request`) pumps until its answer arrives; every
other message it sees is kept in `backlog`, so telemetry that arrives meanwhile is not lost.
Liveness is any authentic message from the vehicle (its sysid, component 1), not only heartbeats,
so a lossy link with lockstep frames at 5+ Hz does not cry wolf; the link is lost after
`link_timeout` seconds without one. A transaction gives up as soon as the link is lost, so a
vehicle that dies mid-transaction is noticed within 3 s (default), not after all retries.
What comes out (`poll`, `next_message`, the backlog) are the link's `Received` records: the
message, whether the link could vouch for it, and the perf_counter when its bytes were read.
"""
from __future__ import annotations

import select
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink import signing
from etgoa_msgs.mavlink.open_link import open_link
from etgoa_msgs.mavlink.received import Received

COMPANION_COMPID = mav.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
COMPANION_COMPIDS = range(mav.MAV_COMP_ID_ONBOARD_COMPUTER, mav.MAV_COMP_ID_ONBOARD_COMPUTER4 + 1)  # 191-194
AUTOPILOT_COMPID = mav.MAV_COMP_ID_AUTOPILOT1  # 1
HEARTBEAT_PERIOD_S = 1.0
# a poll stops reading after a datagram with one of these (what a step's frame is made of), so the
# frame is handled as soon as it is read, not after the telemetry sent behind it is read and
# decoded too (the SITL's three NAMED_VALUE_INT after every ETGOA_SENSOR: 0.09 ms of each step,
# before it was even routed); anything else is drained as before, a flood in one poll
FRAME_TYPES = frozenset({"ETGOA_SENSOR", "ETGOA_DETECTIONS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"})
LINK_TIMEOUT_S = 2.0  # silence (no message at all) this long is a lost link: declared within 3 s


class LinkError(Exception):
    """A transaction with the vehicle failed: which one, and why."""


@dataclass
class VehicleState:
    sysid: int | None = None
    armed: bool = False
    custom_mode: int | None = None
    system_status: int | None = None  # MAV_STATE of the latest heartbeat
    last_heartbeat: float = 0.0
    last_seen: float = 0.0  # clock() of the latest valid message from the vehicle (its sysid, component 1)

    @property
    def critical(self) -> bool:
        """The heartbeat says the vehicle is out of action (a broken rover reports CRITICAL)."""
        return self.system_status in (mav.MAV_STATE_CRITICAL, mav.MAV_STATE_EMERGENCY)


class VehicleLink:
    def __init__(self, url: str, signing_key: bytes | None = None, sysid: int | None = None,
                 on_frame: Callable[[str, bytes], None] | None = None, clock=time.monotonic,
                 link_timeout: float = LINK_TIMEOUT_S, compid: int = COMPANION_COMPID):
        if compid not in COMPANION_COMPIDS:
            raise ValueError(f"component id {compid}: an onboard computer is 191..194")
        self.clock = clock
        self.link_timeout = link_timeout
        # any transport (UDP, TCP, serial); ValueError/LinkOpenError name the URL
        self.link = open_link("vehicle", url, sysid or 1, compid, on_frame=on_frame)
        if signing_key:
            signing.enable(self.link, signing.SigningState(signing_key), link_id=compid)
        # forged or unsigned frames are dropped by the link; say so on stderr, at most every 5 s
        self.rejections = signing.Rejections([self.link], lambda total: None, lambda text: print(
            f"etgoa companion: {text}", file=sys.stderr, flush=True)) if signing_key else None
        self.vehicle = VehicleState(sysid=sysid)
        self.backlog: deque[Received] = deque()
        self._next_heartbeat = 0.0

    # -- basics
    def close(self) -> None:
        self.link.close()

    @property
    def target(self) -> tuple[int, int]:
        return self.vehicle.sysid or 1, AUTOPILOT_COMPID

    def send(self, msg) -> None:
        self.link.send(msg)

    def _heartbeat(self) -> None:
        self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mav.MAV_STATE_ACTIVE, 3))

    def poll(self, timeout: float = 0.05) -> list[Received]:
        """Wait up to `timeout` for datagrams; returns the records of new messages from our vehicle's system."""
        now = self.clock()
        if now >= self._next_heartbeat:
            self._heartbeat()
            self._next_heartbeat = now + HEARTBEAT_PERIOD_S
        wait = max(0.0, min(timeout, self._next_heartbeat - now))
        try:
            ready, _, _ = select.select([self.link], [], [], wait)
        except (OSError, ValueError):
            return []
        if not ready and self.link.connected:
            return []  # (a stream link that is not connected yet is kept up by receive() below)
        out = []
        received = self.link.receive(stop_after=FRAME_TYPES)
        if self.rejections is not None:
            self.rejections.poll(now)
        for rec in received:
            m = rec.msg
            src = m.get_srcSystem()
            # only what the link vouches for tells who the vehicle is and that it lives: on a signed
            # link an unsigned RADIO_STATUS can claim the autopilot's ids, and proves nothing
            if rec.authentic and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == AUTOPILOT_COMPID \
                    and m.type != mav.MAV_TYPE_GCS and (self.vehicle.sysid is None or src == self.vehicle.sysid):
                if self.vehicle.sysid is None:
                    self.vehicle.sysid = src
                    self.link.encoder.srcSystem = src  # an onboard component shares its vehicle's system id
                self.vehicle.last_heartbeat = self.clock()
                self.vehicle.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
                self.vehicle.custom_mode = m.custom_mode
                self.vehicle.system_status = m.system_status
            if self.vehicle.sysid is not None and src != self.vehicle.sysid and not self._for_us(rec):
                continue  # another vehicle's traffic on a shared port
            if rec.authentic and self.vehicle.last_heartbeat and m.get_srcComponent() == AUTOPILOT_COMPID:
                self.vehicle.last_seen = self.clock()  # any frame of the autopilot shows it alive
            out.append(rec)
        return out

    def _for_us(self, rec: Received) -> bool:
        """A command a ground station (another system) sends to this component through the vehicle."""
        m = rec.msg
        return rec.authentic and m.get_type() == "COMMAND_LONG" and m.target_system == self.vehicle.sysid \
            and m.target_component == self.link.compid

    def silent_for(self) -> float:
        """Seconds since the vehicle's latest message (0 before its first heartbeat)."""
        return self.clock() - self.vehicle.last_seen if self.vehicle.last_seen else 0.0

    def healthy(self) -> bool:
        """The vehicle is heard from (no silence longer than `link_timeout`)."""
        return self.vehicle.last_seen > 0 and self.silent_for() <= self.link_timeout

    def lost(self) -> bool:
        """The vehicle fell silent for more than `link_timeout` (False before its first heartbeat)."""
        return self.vehicle.last_seen > 0 and self.silent_for() > self.link_timeout

    def check_alive(self, what: str) -> None:
        """Raise LinkError when the link is lost: a transaction must not outlive its vehicle."""
        if self.lost():
            raise LinkError(f"{what}: link to system {self.vehicle.sysid} lost "
                            f"(nothing heard for {self.silent_for():.1f} s)")

    def next_message(self, timeout: float = 0.05) -> Received | None:
        """The next message's record: first from the backlog, then from the socket (None on timeout)."""
        if not self.backlog:
            self.backlog.extend(self.poll(timeout))
        return self.backlog.popleft() if self.backlog else None

    def wait_autopilot(self, timeout: float, stop: Callable[[], bool] | None = None) -> int | None:
        """Block until the autopilot's heartbeat; returns its system id (None when `stop()` came first)."""
        deadline = self.clock() + timeout
        while self.clock() < deadline:
            self.backlog.extend(self.poll(0.1))
            if self.vehicle.last_heartbeat:
                return self.vehicle.sysid
            if stop and stop():
                return None
        raise LinkError(f"no autopilot heartbeat on {self.link.endpoint} within {timeout:.0f} s")

    # -- transactions
    def request(self, send: Callable[[], None], match: Callable[[object], object], timeout: float,
                retries: int, what: str):
        """Send, then pump until `match(msg)` returns a value (not None); resend on timeout.

        Returns the match value. The records of messages that do not match go to the backlog in order.
        """
        for _attempt in range(retries + 1):
            send()
            deadline = self.clock() + timeout
            while True:
                left = deadline - self.clock()
                if left <= 0:
                    break
                for rec in self.poll(min(left, 0.05)):
                    r = match(rec.msg)
                    if r is not None:
                        return r
                    self.backlog.append(rec)
                self.check_alive(what)
        raise LinkError(f"{what}: no answer from system {self.vehicle.sysid} after {retries + 1} tries "
                        f"of {timeout * 1e3:.0f} ms")

    def read_params(self, names, timeout: float = 0.5, retries: int = 2) -> dict:
        """PARAM_REQUEST_READ each of `names` from the autopilot; {name: value} of those it answered.

        A vehicle without one of them (a real ArduPilot or PX4 autopilot) simply does not
        answer: it is absent from the result after `retries + 1` tries. Other messages go to
        the backlog, so lockstep frames that arrive meanwhile are kept.
        """
        want, got = set(names), {}
        for _attempt in range(retries + 1):
            for name in sorted(want - got.keys()):
                self.send(mav.MAVLink_param_request_read_message(*self.target, name.encode(), -1))
            deadline = self.clock() + timeout
            while want - got.keys() and self.clock() < deadline:
                for rec in self.poll(0.05):
                    m = rec.msg
                    if m.get_type() == "PARAM_VALUE" and m.get_srcComponent() == AUTOPILOT_COMPID \
                            and m.param_id in want:
                        got[m.param_id] = m.param_value
                    else:
                        self.backlog.append(rec)
                self.check_alive("reading parameters")
            if not want - got.keys():
                break
        return got
