"""Periodic telemetry per link: default intervals, SET_MESSAGE_INTERVAL, and what is due when.

Intervals are wall-clock, independent of the grid clock (a GCS wants 4 Hz positions whether
the rover steps once a second or a thousand times). Like ArduPilot, an interval set by a
client applies to the link the request came from, so a companion can ask for fast updates
without flooding the GCS.
"""
from __future__ import annotations

import math

from etgoa_msgs.mavlink import etgoa as dialect

# message id -> default interval in seconds (docs/mavlink.md lists them)
DEFAULT_INTERVALS = {
    dialect.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    dialect.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    dialect.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    dialect.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.25,
    dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.25,
    dialect.MAVLINK_MSG_ID_ATTITUDE: 0.25,
    dialect.MAVLINK_MSG_ID_VFR_HUD: 0.5,
    dialect.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    dialect.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
# produced on request or on change, may be streamed when a client asks
ON_REQUEST = {
    dialect.MAVLINK_MSG_ID_HOME_POSITION,
    dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    dialect.MAVLINK_MSG_ID_ETGOA_SENSOR,
}
STREAMABLE = set(DEFAULT_INTERVALS) | ON_REQUEST
MIN_INTERVAL = 0.001  # faster requests are clamped: 1 kHz is far past anything useful here


class StreamTable:
    def __init__(self, now: float):
        self.interval = dict(DEFAULT_INTERVALS)  # msg id -> seconds; absent = off
        # stagger the first emissions a little so one poll does not burst every stream
        self.next_due = {m: now + 0.01 * i for i, m in enumerate(self.interval)}

    def set_interval(self, msg_id: int, interval_us: float, now: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, >0 microseconds."""
        if msg_id not in STREAMABLE or not math.isfinite(interval_us):
            return False  # NaN or inf would poison every later deadline
        if interval_us < 0:
            self.interval.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
            return True
        if interval_us == 0:
            if msg_id in DEFAULT_INTERVALS:
                self.interval[msg_id] = DEFAULT_INTERVALS[msg_id]
            else:
                self.interval.pop(msg_id, None)
                self.next_due.pop(msg_id, None)
                return True
        else:
            self.interval[msg_id] = max(interval_us / 1e6, MIN_INTERVAL)
        self.next_due[msg_id] = now
        return True

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL semantics: -1 off, 0 not available, else microseconds."""
        if msg_id not in STREAMABLE:
            return 0
        iv = self.interval.get(msg_id)
        return -1 if iv is None else int(round(iv * 1e6))

    def due(self, now: float) -> list[int]:
        out = []
        for m, t in self.next_due.items():
            if now >= t:
                out.append(m)
                iv = self.interval[m]
                nt = t + iv
                self.next_due[m] = nt if nt > now else now + iv  # no catch-up bursts after a stall
        return out

    def next_deadline(self) -> float:
        return min(self.next_due.values(), default=math.inf)
