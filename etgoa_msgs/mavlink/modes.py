"""ArduPilot Rover modes and the HEARTBEAT that announces them.

custom_mode carries the Rover mode number (ArduPilot's Rover mode table); base_mode always
has CUSTOM_MODE_ENABLED, plus SAFETY_ARMED when armed, plus AUTO/GUIDED_ENABLED like
ArduPilot so that generic GCSs colour the mode right.
"""
from __future__ import annotations

from enum import IntEnum

from etgoa_msgs.mavlink import etgoa as dialect


class RoverMode(IntEnum):
    MANUAL = 0
    HOLD = 4
    AUTO = 10
    RTL = 11
    GUIDED = 15


MODE_BY_NAME = {m.name: m for m in RoverMode}


def base_mode(mode: RoverMode, armed: bool) -> int:
    b = dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        b |= dialect.MAV_MODE_FLAG_SAFETY_ARMED
    if mode in (RoverMode.AUTO, RoverMode.RTL):
        b |= dialect.MAV_MODE_FLAG_AUTO_ENABLED | dialect.MAV_MODE_FLAG_STABILIZE_ENABLED
    elif mode == RoverMode.GUIDED:
        b |= dialect.MAV_MODE_FLAG_GUIDED_ENABLED | dialect.MAV_MODE_FLAG_STABILIZE_ENABLED
    elif mode == RoverMode.MANUAL:
        b |= dialect.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    return b


def heartbeat(mode: RoverMode, armed: bool, system_status: int):
    return dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GROUND_ROVER, dialect.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode(mode, armed), int(mode), system_status, 3)


def parse_mode(value) -> RoverMode | None:
    """A mode from its number (custom_mode) or name; None if Rover has no such mode here."""
    try:
        return RoverMode(int(value))
    except (ValueError, TypeError):
        return MODE_BY_NAME.get(str(value).upper())
