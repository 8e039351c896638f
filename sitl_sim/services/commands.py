"""The command protocol: COMMAND_LONG / COMMAND_INT in, exactly one COMMAND_ACK out.

Both messages are normalised to one `Command`; each supported MAV_CMD maps to a handler
that asks the autopilot, its mission run or its telemetry (sitl_sim.autopilot,
.mission_run, .telemetry_streams, through the methods named below) and returns a
MAV_RESULT plus any messages that must follow the ACK (REQUEST_MESSAGE answers come after
their ACK, as the spec orders). Anything not in the table is acknowledged UNSUPPORTED, so
no client ever waits for an answer that will not come. A repeated command (the client's
retry, `confirmation` > 0) is simply executed again: every handler is idempotent.

The legacy SET_MODE message is handled here too because ArduPilot acknowledges it as a
command, with a COMMAND_ACK whose command is the message id.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from etgoa_msgs.mavlink import etgoa as dialect
from etgoa_msgs.mavlink.modes import parse_mode
from sitl_sim.services.mission import Peer

R = dialect  # MAV_RESULT_* names read better as R.MAV_RESULT_ACCEPTED


@dataclass(frozen=True)
class Command:
    command: int
    p: tuple  # param1..param7 as floats; for COMMAND_INT p5/p6 are the raw int32 x/y
    is_int: bool
    frame: int
    sender: Peer

    @classmethod
    def from_message(cls, m, sender: Peer) -> "Command":
        if m.get_type() == "COMMAND_INT":
            p = (m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)
            return cls(m.command, p, True, m.frame, sender)
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        return cls(m.command, p, False, dialect.MAV_FRAME_GLOBAL, sender)

    def latlon_e7(self) -> tuple[int, int] | None:
        """Position params as degrees * 1e7; None when unset (NaN or 0/0, the spec's 'no change')."""
        x, y = self.p[4], self.p[5]
        if self.is_int:
            return None if (x == 0 and y == 0) else (int(x), int(y))
        if x is None or y is None or math.isnan(x) or math.isnan(y) or (x == 0 and y == 0):
            return None
        return round(x * 1e7), round(y * 1e7)


def ack(cmd: Command, result: int):
    return dialect.MAVLink_command_ack_message(cmd.command, result, 0, 0, cmd.sender.sysid, cmd.sender.compid)


def _int_param(v, default=-1) -> int:
    try:
        return default if v is None or math.isnan(v) else int(v)
    except (TypeError, ValueError):
        return default


class CommandService:
    MESSAGES = ("COMMAND_LONG", "COMMAND_INT", "SET_MODE")

    def __init__(self, autopilot, mission, telemetry):
        self.ap = autopilot
        self.mission = mission
        self.telemetry = telemetry

    def handle(self, msg, sender: Peer) -> list:
        """Messages to send (ACK first): list of (msg, peer)."""
        if msg.get_type() == "SET_MODE":
            return self._legacy_set_mode(msg, sender)
        cmd = Command.from_message(msg, sender)
        handler = self._TABLE.get(cmd.command)
        after: list = []
        if handler is None:
            result = R.MAV_RESULT_UNSUPPORTED
        else:
            try:
                result, after = handler(self, cmd)
            except Exception:  # a bad parameter must cost the client an ACK, not the vehicle its loop
                result, after = R.MAV_RESULT_FAILED, []
        return [(ack(cmd, result), sender)] + after

    def _legacy_set_mode(self, m, sender: Peer) -> list:
        mode = parse_mode(m.custom_mode) if m.base_mode & dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
        result = R.MAV_RESULT_DENIED if mode is None else self.ap.set_mode(mode)
        return [(dialect.MAVLink_command_ack_message(dialect.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                     sender.sysid, sender.compid), sender)]

    # -- handlers: (self, cmd) -> (MAV_RESULT, [(msg, peer) to send after the ACK])
    def _arm(self, c):
        force = abs(c.p[1] - 21196) < 0.5  # the magic number that forces (dis)arming
        return self.ap.arm(c.p[0] >= 0.5, force), []

    def _set_mode(self, c):
        if not int(c.p[0]) & dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return R.MAV_RESULT_DENIED, []  # only ArduPilot custom modes mean anything here
        mode = parse_mode(_int_param(c.p[1]))
        if mode is None:
            return R.MAV_RESULT_DENIED, []
        return self.ap.set_mode(mode), []

    def _rtl(self, c):
        return self.ap.set_mode(parse_mode(11)), []

    def _reposition(self, c):
        pos = c.latlon_e7()
        if pos is None:
            return R.MAV_RESULT_DENIED, []
        change_mode = bool(_int_param(c.p[1], 0) & dialect.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        return self.ap.reposition(pos[0], pos[1], change_mode), []

    def _mission_start(self, c):
        return self.mission.start(_int_param(c.p[0], 0), _int_param(c.p[1], 0)), []

    def _set_mission_current(self, c):
        return self.mission.set_current(_int_param(c.p[0]), _int_param(c.p[1], 0) == 1), []

    def _set_home(self, c):
        return self.ap.set_home(c.p[0] >= 0.5, c.latlon_e7()), []

    def _pause_continue(self, c):
        return self.ap.pause_continue(c.p[0] >= 0.5), []

    def _request_message(self, c):
        msg = self.telemetry.message(_int_param(c.p[0]))
        if msg is None:
            return R.MAV_RESULT_DENIED, []
        return R.MAV_RESULT_ACCEPTED, [(msg, c.sender)]

    def _request_capabilities(self, c):
        return R.MAV_RESULT_ACCEPTED, [(self.telemetry.message(dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION), c.sender)]

    def _request_home(self, c):
        return R.MAV_RESULT_ACCEPTED, [(self.telemetry.message(dialect.MAVLINK_MSG_ID_HOME_POSITION), c.sender)]

    def _set_interval(self, c):
        ok = self.telemetry.set_interval(c.sender.link, _int_param(c.p[0]), c.p[1])
        return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_DENIED), []

    def _get_interval(self, c):
        msg_id = _int_param(c.p[0])
        us = self.telemetry.interval_us(c.sender.link, msg_id)
        return R.MAV_RESULT_ACCEPTED, [(dialect.MAVLink_message_interval_message(msg_id, us), c.sender)]

    def _reboot(self, c):
        # param1 = 1: reboot the autopilot, which for the simulator is: start a new episode
        if _int_param(c.p[0], 0) != 1:
            return R.MAV_RESULT_UNSUPPORTED, []
        return self.ap.reset_episode(), []

    _TABLE = {
        dialect.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
        dialect.MAV_CMD_DO_SET_MODE: _set_mode,
        dialect.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
        dialect.MAV_CMD_DO_REPOSITION: _reposition,
        dialect.MAV_CMD_MISSION_START: _mission_start,
        dialect.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
        dialect.MAV_CMD_DO_SET_HOME: _set_home,
        dialect.MAV_CMD_DO_PAUSE_CONTINUE: _pause_continue,
        dialect.MAV_CMD_REQUEST_MESSAGE: _request_message,
        dialect.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_capabilities,
        dialect.MAV_CMD_GET_HOME_POSITION: _request_home,
        dialect.MAV_CMD_SET_MESSAGE_INTERVAL: _set_interval,
        dialect.MAV_CMD_GET_MESSAGE_INTERVAL: _get_interval,
        dialect.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
    }
