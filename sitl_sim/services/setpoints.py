"""SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED as ArduPilot Rover takes them: a position
setpoint moves the GUIDED target, anything else is ignored.

Outside GUIDED, and for setpoints that carry no position (velocity or attitude only),
ArduPilot ignores them silently, so do we: the spec gives these messages no ACK.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect
from etgoa_msgs.mavlink.modes import RoverMode

POSITION_IGNORED = 0b111  # type_mask bits x, y, z all set: no position in this setpoint


class Setpoints:
    MESSAGES = ("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED")

    def __init__(self, autopilot, frame):
        self.ap = autopilot
        self.frame = frame

    def handle(self, m, peer) -> list:
        if self.ap.mode != RoverMode.GUIDED or m.type_mask & POSITION_IGNORED == POSITION_IGNORED:
            return []
        if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            self.ap.guide_to(self.frame.nearest_cell(m.lat_int / 1e7, m.lon_int / 1e7))
        elif m.coordinate_frame == dialect.MAV_FRAME_LOCAL_NED:
            fx, fy = self.frame.ned_to_cell(m.x, m.y)
            self.ap.guide_to(self.frame.clip(round(fx), round(fy)))
        return []
