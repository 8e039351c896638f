"""The companion's side of the MAVLink mission and command protocols.

Upload (https://mavlink.io/en/services/mission.html):
    -> MISSION_COUNT(n)
    <- MISSION_REQUEST_INT(seq)   (or legacy MISSION_REQUEST)   -> MISSION_ITEM_INT(seq)   ... n times
    <- MISSION_ACK(MAV_MISSION_ACCEPTED)
The vehicle drives the exchange; we answer each request (repeats included, as the spec
requires when our item was lost) and time out when nothing arrives for TIMEOUT_S, resending
what we sent last, at most RETRIES times. Download is the mirror image. Make-current is
MAV_CMD_DO_SET_MISSION_CURRENT, confirmed by COMMAND_ACK and then MISSION_CURRENT. The mission
state (MISSION_CURRENT, with `mission_state`) is asked for with MAV_CMD_REQUEST_MESSAGE.
Every exchange gives up at once when the link is lost (VehicleLink.check_alive).

A goal mission is ArduPilot-shaped: item 0 is home, item 1 a NAV_WAYPOINT at the goal.

Guided goals (`--goal-by reposition`): MAV_CMD_DO_REPOSITION as COMMAND_INT (frame GLOBAL_INT,
lat/lon in degE7, flag CHANGE_MODE so the vehicle may switch to its guided mode), confirmed by
COMMAND_ACK. Vehicles that do not answer DO_SET_MISSION_CURRENT (MAVSDK's MissionRawServer)
take the legacy MISSION_SET_CURRENT message (`set_current_legacy`). PX4-style autopilots
spell modes as main/sub mode (`set_mode_px4`), ArduPilot as one mode number (`set_mode`).
"""
from __future__ import annotations

from dataclasses import dataclass

from companion.vehicle_link import LinkError, VehicleLink
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.modes import MODE_BY_NAME  # ArduPilot Rover's mode numbers

TIMEOUT_S = 1.5  # the mission protocol's default timeout
ITEM_TIMEOUT_S = 0.25  # download: an item not in within this long is requested again (the spec's item timeout)
RETRIES = 5
COMMAND_TIMEOUT_S = 1.0
COMMAND_RETRIES = 3



@dataclass(frozen=True)
class Waypoint:
    lat: float
    lon: float
    alt: float = 0.0
    command: int = mav.MAV_CMD_NAV_WAYPOINT
    frame: int = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def goal_mission(home: tuple[float, float], goal: tuple[float, float]) -> list[Waypoint]:
    return [Waypoint(home[0], home[1], frame=mav.MAV_FRAME_GLOBAL_INT), Waypoint(goal[0], goal[1])]


def _item(target, seq: int, wp: Waypoint, current: int):
    return mav.MAVLink_mission_item_int_message(
        target[0], target[1], seq, wp.frame, wp.command, current, 1, 0, 0, 0, float("nan"),
        int(round(wp.lat * 1e7)), int(round(wp.lon * 1e7)), wp.alt, mav.MAV_MISSION_TYPE_MISSION)


def upload(link: VehicleLink, items: list[Waypoint]) -> None:
    """Write a mission; returns when the vehicle accepted it, raises LinkError otherwise."""
    tgt = link.target
    count = mav.MAVLink_mission_count_message(tgt[0], tgt[1], len(items), mav.MAV_MISSION_TYPE_MISSION)
    last_sent = count
    link.send(count)
    tries = 0
    deadline = link.clock() + TIMEOUT_S
    while True:
        if link.clock() > deadline:
            tries += 1
            if tries > RETRIES:
                raise LinkError(f"mission upload to system {tgt[0]}: no request or ack after {RETRIES} retries")
            link.send(last_sent)
            deadline = link.clock() + TIMEOUT_S
        for rec in link.poll(0.02):
            m = rec.msg
            t = m.get_type()
            if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.target_component == link.link.compid \
                    and getattr(m, "mission_type", 0) == mav.MAV_MISSION_TYPE_MISSION:
                if not 0 <= m.seq < len(items):
                    continue  # out of range: ignore, the vehicle will time out and re-request
                last_sent = _item(tgt, m.seq, items[m.seq], int(m.seq == 1))
                link.send(last_sent)
                deadline = link.clock() + TIMEOUT_S
            elif t == "MISSION_ACK" and m.target_component == link.link.compid \
                    and getattr(m, "mission_type", 0) == mav.MAV_MISSION_TYPE_MISSION:
                if m.type == mav.MAV_MISSION_ACCEPTED:
                    return
                raise LinkError(f"mission upload to system {tgt[0]} refused: MISSION_ACK type {m.type}")
            else:
                link.backlog.append(rec)
        link.check_alive(f"mission upload to system {tgt[0]}")


def download(link: VehicleLink) -> list[Waypoint]:
    """Read the vehicle's mission (used by a restarted companion to resume)."""
    tgt = link.target
    cid = link.link.compid
    n = link.request(
        lambda: link.send(mav.MAVLink_mission_request_list_message(tgt[0], tgt[1], mav.MAV_MISSION_TYPE_MISSION)),
        lambda m: m.count if m.get_type() == "MISSION_COUNT" and m.target_component == cid else None,
        TIMEOUT_S, RETRIES, "mission download (count)")
    items = []
    for seq in range(n):
        it = link.request(
            lambda: link.send(mav.MAVLink_mission_request_int_message(tgt[0], tgt[1], seq,
                                                                      mav.MAV_MISSION_TYPE_MISSION)),
            lambda m: m if m.get_type() == "MISSION_ITEM_INT" and m.seq == seq else None,
            ITEM_TIMEOUT_S, RETRIES, f"mission download (item {seq})")  # we drive the exchange: 250 ms per item
        items.append(Waypoint(it.x / 1e7, it.y / 1e7, it.z, it.command, it.frame))
    link.send(mav.MAVLink_mission_ack_message(tgt[0], tgt[1], mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_MISSION))
    return items


def command(link: VehicleLink, cmd: int, *params: float, what: str = "") -> None:
    """COMMAND_LONG until its COMMAND_ACK; raises LinkError on refusal or silence."""
    tgt = link.target
    p = list(params) + [0.0] * (7 - len(params))
    attempt = [0]

    def send():
        link.send(mav.MAVLink_command_long_message(tgt[0], tgt[1], cmd, min(attempt[0], 255), *p))
        attempt[0] += 1  # the confirmation field counts retransmissions

    result = link.request(send, lambda m: m.result if m.get_type() == "COMMAND_ACK" and m.command == cmd else None,
                          COMMAND_TIMEOUT_S, COMMAND_RETRIES, what or f"command {cmd}")
    if result != mav.MAV_RESULT_ACCEPTED:
        raise LinkError(f"{what or f'command {cmd}'} refused by system {tgt[0]}: MAV_RESULT {result}")


def set_current(link: VehicleLink, seq: int) -> None:
    """Make item `seq` current: COMMAND_ACK accepted and MISSION_CURRENT(seq), in either order."""
    tgt = link.target
    cmd = mav.MAV_CMD_DO_SET_MISSION_CURRENT
    seen = {"ack": None, "current": False}

    def match(m):
        t = m.get_type()
        if t == "COMMAND_ACK" and m.command == cmd:
            seen["ack"] = m.result
        elif t == "MISSION_CURRENT" and m.seq == seq:
            seen["current"] = True
        else:
            return None
        if seen["ack"] is not None and seen["ack"] != mav.MAV_RESULT_ACCEPTED:
            return False
        return True if seen["ack"] is not None and seen["current"] else None

    ok = link.request(lambda: link.send(mav.MAVLink_command_long_message(tgt[0], tgt[1], cmd, 0, seq, 0, 0, 0, 0, 0,
                                                                         0)),
                      match, COMMAND_TIMEOUT_S, COMMAND_RETRIES, f"set mission current {seq}")
    if not ok:
        raise LinkError(f"set mission current {seq} refused by system {tgt[0]}: MAV_RESULT {seen['ack']}")


def set_current_legacy(link: VehicleLink, seq: int) -> bool:
    """MISSION_SET_CURRENT (deprecated, but what MAVSDK's mission server takes): True when a
    MISSION_CURRENT(seq) confirms it within the command timeout. Not every vehicle echoes it, so
    an unconfirmed switch is the caller's to judge (MAVSDK's shows it by driving item `seq`)."""
    tgt = link.target
    try:
        return bool(link.request(lambda: link.send(mav.MAVLink_mission_set_current_message(tgt[0], tgt[1], seq)),
                                 lambda m: True if m.get_type() == "MISSION_CURRENT" and m.seq == seq else None,
                                 COMMAND_TIMEOUT_S / 2, 1, f"set mission current {seq} (legacy)"))
    except LinkError:
        link.check_alive(f"set mission current {seq} (legacy)")
        return False


def reposition(link: VehicleLink, lat: float, lon: float, alt: float = 0.0) -> None:
    """MAV_CMD_DO_REPOSITION (COMMAND_INT) to a position, allowing a switch to the guided mode."""
    tgt = link.target
    cmd = mav.MAV_CMD_DO_REPOSITION
    lat_e7, lon_e7 = round(lat * 1e7), round(lon * 1e7)
    result = link.request(
        lambda: link.send(mav.MAVLink_command_int_message(tgt[0], tgt[1], mav.MAV_FRAME_GLOBAL_INT, cmd, 0, 0, -1.0,
                                                          float(mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), 0.0,
                                                          float("nan"), lat_e7, lon_e7, alt)),
        lambda m: m.result if m.get_type() == "COMMAND_ACK" and m.command == cmd else None,
        COMMAND_TIMEOUT_S, COMMAND_RETRIES, "reposition")
    if result != mav.MAV_RESULT_ACCEPTED:
        raise LinkError(f"reposition refused by system {tgt[0]}: MAV_RESULT {result}")


def mission_current(link: VehicleLink):
    """The vehicle's MISSION_CURRENT now (`seq`, `total`, `mission_state`): MAV_CMD_REQUEST_MESSAGE.

    Any MISSION_CURRENT that arrives after the request counts: it is at least as new as what was
    there when we asked, and the 1 Hz stream answers a vehicle that refuses the request.
    Raises LinkError when none comes.
    """
    tgt = link.target
    attempt = [0]

    def send():
        link.send(mav.MAVLink_command_long_message(tgt[0], tgt[1], mav.MAV_CMD_REQUEST_MESSAGE, min(attempt[0], 255),
                                                   mav.MAVLINK_MSG_ID_MISSION_CURRENT, 0, 0, 0, 0, 0, 0))
        attempt[0] += 1

    return link.request(send, lambda m: m if m.get_type() == "MISSION_CURRENT" else None,
                        COMMAND_TIMEOUT_S, COMMAND_RETRIES, "mission state")


def arm(link: VehicleLink) -> None:
    command(link, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")


PX4_MODES = {"AUTO": (4, 4), "GUIDED": (4, 3), "HOLD": (4, 3)}  # (main, sub): AUTO.MISSION, AUTO.LOITER


def px4_mode(custom_mode: int | None) -> tuple[int, int]:
    """(main, sub) of a PX4-style heartbeat custom_mode."""
    c = int(custom_mode or 0)
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def set_mode_px4(link: VehicleLink, mode: str) -> None:
    main, sub = PX4_MODES[mode]
    command(link, mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub,
            what=f"mode {mode} (main {main}, sub {sub})")


def set_mode(link: VehicleLink, mode: str) -> None:
    command(link, mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_BY_NAME[mode],
            what=f"mode {mode}")


class Readback:
    """A mission download that waits for nothing: the answers come through the caller's message
    loop (`on_message`), the timeouts through `poll(now)`; `items` when done, `error` when not.

    The same exchange as `download`, the same retries and item timeout, but the companion's
    step never waits for it (the blocking read-back took a median 3.8 ms of the step it ran in).
    `cancel()` voids it: a read that crossed our own upload says nothing about anyone else's.
    """

    def __init__(self, link: VehicleLink):
        self.link = link
        self.items: list[Waypoint] | None = None
        self.error: str | None = None
        self._count: int | None = None
        self._got: list[Waypoint] = []
        self._tries = 0
        self._deadline = 0.0
        self.active = False

    def start(self, now: float) -> None:
        self.items, self.error, self._count, self._got, self._tries, self.active = None, None, None, [], 0, True
        self._send(now)

    def cancel(self) -> None:
        self.active = False
        self.items = None

    def _send(self, now: float) -> None:
        tgt = self.link.target
        if self._count is None:
            self.link.send(mav.MAVLink_mission_request_list_message(tgt[0], tgt[1], mav.MAV_MISSION_TYPE_MISSION))
            self._deadline = now + TIMEOUT_S
        else:
            self.link.send(mav.MAVLink_mission_request_int_message(tgt[0], tgt[1], len(self._got),
                                                                   mav.MAV_MISSION_TYPE_MISSION))
            self._deadline = now + ITEM_TIMEOUT_S

    def on_message(self, m, now: float) -> None:
        """MISSION_COUNT / MISSION_ITEM_INT from the autopilot (others are ignored)."""
        if not self.active or (m.get_srcSystem(), m.get_srcComponent()) != self.link.target \
                or m.target_component != self.link.link.compid \
                or getattr(m, "mission_type", 0) != mav.MAV_MISSION_TYPE_MISSION:
            return
        t = m.get_type()
        if t == "MISSION_COUNT" and self._count is None:
            self._count, self._tries = m.count, 0
        elif t == "MISSION_ITEM_INT" and self._count is not None and m.seq == len(self._got):
            self._got.append(Waypoint(m.x / 1e7, m.y / 1e7, m.z, m.command, m.frame))
            self._tries = 0
        else:
            return
        if len(self._got) == self._count:
            tgt = self.link.target
            self.link.send(mav.MAVLink_mission_ack_message(tgt[0], tgt[1], mav.MAV_MISSION_ACCEPTED,
                                                           mav.MAV_MISSION_TYPE_MISSION))
            self.items, self.active = self._got, False
        else:
            self._send(now)

    def poll(self, now: float) -> None:
        """Resend what went unanswered; after RETRIES, give up (`error` says what)."""
        if not self.active or now < self._deadline:
            return
        self._tries += 1
        if self._tries > RETRIES:
            what = "count" if self._count is None else f"item {len(self._got)}"
            self.error = (f"mission download ({what}): no answer from system {self.link.target[0]} "
                          f"after {RETRIES + 1} tries")
            self.active = False
            return
        self._send(now)
