"""The telemetry streams the companion reads, asked for rather than assumed.

An autopilot's stream rates are per port, and on a port nobody configured they may be 0
(ArduPilot's SRn_* parameters, PX4's MAV_n_MODE): the companion would then never see where the
vehicle is. So at start it asks for each stream it reads, on its own link:

    -> COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval in µs
    <- COMMAND_ACK

(https://mavlink.io/en/services/message_interval.html). The requests are not waited for: the
episode's first frame is not held up, and the answers come through the router. A refusal (or
no answer within WATCH_S) gets the older REQUEST_DATA_STREAM that ArduPilot before 4.0 needs,
once. A stream still not heard WATCH_S after that is named in one log line with what to set.
HEARTBEAT needs no request (every MAVLink component sends it at 1 Hz); the ETGOA frames of the
project's SITL come whatever is asked.
"""
from __future__ import annotations

import logging

from etgoa_msgs.mavlink import etgoa as mav

log = logging.getLogger("etgoa.companion")
WATCH_S = 5.0  # a requested stream not heard this long after the request is reported

# message -> (interval s, why, the older data stream that carries it in ArduPilot)
NEEDED = {
    "GLOBAL_POSITION_INT": (0.25, "the position for the companion's own steps on a vehicle without ETGOA frames",
                            mav.MAV_DATA_STREAM_POSITION),
    "MISSION_CURRENT": (1.0, "the mission state (delivered, complete, the item driven)",
                        mav.MAV_DATA_STREAM_EXTENDED_STATUS),
}


class StreamRequests:
    def __init__(self, link, needed: dict = NEEDED):
        self.link = link
        self.needed = needed
        self.seen: set[str] = set()
        self.deadline: float | None = None
        self.legacy_sent = False
        self.reported = False

    def start(self, now: float) -> None:
        sysid, comp = self.link.target
        for name, (interval, _why, _stream) in self.needed.items():
            msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}")
            self.link.send(mav.MAVLink_command_long_message(sysid, comp, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                            msg_id, interval * 1e6, 0, 0, 0, 0, 0))
        self.deadline = now + WATCH_S
        log.info("asked for %s (SET_MESSAGE_INTERVAL)", ", ".join(
            f"{n} every {i * 1e3:.0f} ms" for n, (i, _, _) in self.needed.items()))

    def note(self, msg_type: str) -> None:
        """Every message from the vehicle passes here (a set lookup)."""
        if msg_type in self.needed:
            self.seen.add(msg_type)

    def on_ack(self, m) -> None:
        if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL and m.result not in (mav.MAV_RESULT_ACCEPTED,
                                                                             mav.MAV_RESULT_IN_PROGRESS):
            self._legacy(f"SET_MESSAGE_INTERVAL refused (MAV_RESULT {m.result})")

    def _legacy(self, why: str) -> None:
        if self.legacy_sent:
            return
        self.legacy_sent = True
        sysid, comp = self.link.target
        for name, (interval, _why, stream) in self.needed.items():
            if name not in self.seen:
                self.link.send(mav.MAVLink_request_data_stream_message(sysid, comp, stream,
                                                                       max(1, round(1 / interval)), 1))
        log.info("%s: asking with REQUEST_DATA_STREAM as older ArduPilot needs", why)
        if self.deadline is not None:
            self.deadline = self.link.clock() + WATCH_S

    def check(self, now: float) -> None:
        """Called from the loop: once, after the wait, name every stream that did not come."""
        if self.deadline is None or self.reported or now < self.deadline:
            return
        missing = [n for n in self.needed if n not in self.seen]
        if missing and not self.legacy_sent:
            return self._legacy(f"no {', '.join(missing)} within {WATCH_S:.0f} s")
        self.reported = True
        for name in missing:
            interval, why, _ = self.needed[name]
            log.warning("no %s from the vehicle %.0f s after asking for it every %.0f ms (SET_MESSAGE_INTERVAL, then "
                        "REQUEST_DATA_STREAM): it carries %s; set this port's stream rates on the autopilot "
                        "(ArduPilot SRn_POSITION / SRn_EXT_STAT, PX4 MAV_n_MODE)", name, 2 * WATCH_S,
                        interval * 1e3, why)
