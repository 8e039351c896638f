"""The mission protocol, vehicle side, as a state machine without sockets.

`MissionProtocol.handle(msg, peer, now)` and `.poll(now)` return the messages to send, each
with the peer it goes to (None = every link), so the whole protocol is testable by feeding
messages in. It follows https://mavlink.io/en/services/mission.html:

- Upload: MISSION_COUNT -> we request seq 0..count-1 with MISSION_REQUEST_INT -> each
  MISSION_ITEM_INT (or legacy MISSION_ITEM) -> MISSION_ACK(ACCEPTED) after the last. Items must
  arrive in order; an out-of-sequence or duplicated item is dropped and the expected one
  re-requested. With no item for ITEM_TIMEOUT we re-request, at most MAX_RETRIES times; then
  the upload is cancelled (MISSION_ACK OPERATION_CANCELLED), which after the spec's 1.5 s
  default timeout is how a client that vanished mid-upload is let go. The new mission
  replaces the old one only when complete (uploads are atomic, unlike ArduPilot's); an error
  leaves the old mission in place.
- Download: MISSION_REQUEST_LIST -> MISSION_COUNT; then every MISSION_REQUEST_INT or legacy
  MISSION_REQUEST is answered with MISSION_ITEM_INT (the spec's rule for the deprecated
  request). Downloads are stateless on the vehicle: any item may be asked for at any time.
- Clear: MISSION_CLEAR_ALL -> MISSION_ACK. Uploading count 0 clears too.
- Mission types: the flight plan (0) is stored; geofence (1) and rally (2) are answered with
  a count of 0, clear is accepted, uploads are refused with MAV_MISSION_UNSUPPORTED.

Item 0 is home, as in ArduPilot: an uploaded item 0 is accepted and not used, downloads
report the vehicle's current home there, and navigation starts at item 1.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

from etgoa_msgs.mavlink import etgoa as dialect

ITEM_TIMEOUT = 0.25  # s, the spec's timeout when waiting for a mission item
MAX_RETRIES = 5  # re-requests before giving up: 6 x 0.25 s = the spec's 1.5 s default timeout
ACK_REPEAT_WINDOW = 1.5  # s: a repeated last item after ACCEPTED means our ACK was lost
MAX_ITEMS = 1000

MISSION, FENCE, RALLY, ALL = (dialect.MAV_MISSION_TYPE_MISSION, dialect.MAV_MISSION_TYPE_FENCE,
                              dialect.MAV_MISSION_TYPE_RALLY, dialect.MAV_MISSION_TYPE_ALL)

GLOBAL_FRAMES = {
    dialect.MAV_FRAME_GLOBAL, dialect.MAV_FRAME_GLOBAL_RELATIVE_ALT, dialect.MAV_FRAME_GLOBAL_INT,
    dialect.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, dialect.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    dialect.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
LOCAL_FRAMES = {dialect.MAV_FRAME_LOCAL_NED}
# navigation items that carry a position the rover drives to
POSITIONAL_NAV = {
    dialect.MAV_CMD_NAV_WAYPOINT, dialect.MAV_CMD_NAV_LOITER_UNLIM, dialect.MAV_CMD_NAV_LOITER_TURNS,
    dialect.MAV_CMD_NAV_LOITER_TIME, dialect.MAV_CMD_NAV_LAND, dialect.MAV_CMD_NAV_TAKEOFF,
}


@dataclass(frozen=True)
class Peer:
    """Who a transfer is with: the link it arrived on and the sender's ids."""

    link: object
    sysid: int
    compid: int


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int  # latitude * 1e7 (global frames), metres * 1e4 (local frames), raw otherwise
    y: int
    z: float
    mission_type: int = MISSION

    @classmethod
    def from_message(cls, m) -> "MissionItem":
        """From MISSION_ITEM_INT, or legacy MISSION_ITEM whose x/y are plain floats."""
        mtype = getattr(m, "mission_type", MISSION)
        if m.get_type() == "MISSION_ITEM":
            scale = 1e7 if m.frame in GLOBAL_FRAMES else 1e4 if m.frame in LOCAL_FRAMES else 1.0
            x, y = _int32(m.x * scale), _int32(m.y * scale)
        else:
            x, y = m.x, m.y
        return cls(m.seq, m.frame, m.command, m.current, m.autocontinue,
                   m.param1, m.param2, m.param3, m.param4, x, y, m.z, mtype)

    def message(self, target: Peer, current: bool):
        return dialect.MAVLink_mission_item_int_message(
            target.sysid, target.compid, self.seq, self.frame, self.command, int(current), self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z, self.mission_type)

    @property
    def is_positional(self) -> bool:
        return self.command in POSITIONAL_NAV or self.command == dialect.MAV_CMD_NAV_RETURN_TO_LAUNCH


def _int32(v: float) -> int:
    return max(-(2 ** 31), min(2 ** 31 - 1, round(v)))


def validate(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for one uploaded item (ACCEPTED when it can be stored)."""
    if item.seq == 0:
        return dialect.MAV_MISSION_ACCEPTED  # home: not used, whatever it holds
    if item.command in POSITIONAL_NAV:
        if item.frame not in GLOBAL_FRAMES | LOCAL_FRAMES:
            return dialect.MAV_MISSION_UNSUPPORTED_FRAME
        if item.frame in GLOBAL_FRAMES:
            if not -90e7 <= item.x <= 90e7:
                return dialect.MAV_MISSION_INVALID_PARAM5_X
            if not -180e7 <= item.y <= 180e7:
                return dialect.MAV_MISSION_INVALID_PARAM6_Y
    return dialect.MAV_MISSION_ACCEPTED


@dataclass
class MissionStore:
    """The stored flight plan. items[0] is the home slot; current is the item being executed."""

    items: list[MissionItem] = field(default_factory=list)
    current: int = 0
    opaque_id: int = 0  # changes with every stored plan

    @property
    def count(self) -> int:
        """Items including home (what MISSION_COUNT reports: at least 1, the home item)."""
        return max(len(self.items), 1)

    @property
    def last_seq(self) -> int:
        return len(self.items) - 1

    @property
    def has_mission(self) -> bool:
        return len(self.items) > 1

    def replace(self, items: list[MissionItem]) -> None:
        self.items = items
        self.current = 1 if len(items) > 1 else 0
        self.opaque_id = (self.opaque_id + 1) & 0xFFFFFFFF

    def clear(self) -> None:
        self.replace([])


@dataclass
class _Upload:
    peer: Peer
    count: int
    items: list
    expected: int = 0
    deadline: float = 0.0
    retries: int = 0


@dataclass
class _Completed:
    peer: Peer
    count: int
    until: float


class MissionProtocol:
    """Vehicle side of the mission protocol over one MissionStore.

    home_item(target) gives item 0 for downloads; on_stored() is called after a plan was
    replaced or cleared (the vehicle resets its mission progress there); on_set_current(seq)
    -> bool handles MISSION_SET_CURRENT (the vehicle broadcasts MISSION_CURRENT or explains).
    """

    def __init__(self, store: MissionStore, home_item: Callable[[], MissionItem],
                 on_stored: Callable[[], None] = lambda: None,
                 on_set_current: Callable[[int], list] = lambda seq: []):
        self.store = store
        self.home_item = home_item
        self.on_stored = on_stored
        self.on_set_current = on_set_current
        self.upload: _Upload | None = None
        self.completed: _Completed | None = None
        self.cancelled_uploads = 0  # timeouts, for tests and the exit summary

    # -- entry points
    def handle(self, msg, peer: Peer, now: float) -> list:
        t = msg.get_type()
        h = self._HANDLERS.get(t)
        return h(self, msg, peer, now) if h else []

    def poll(self, now: float) -> list:
        up = self.upload
        if up is None or now < up.deadline:
            return []
        if up.retries >= MAX_RETRIES:
            self.upload = None
            self.cancelled_uploads += 1
            return [(self._ack(up.peer, dialect.MAV_MISSION_OPERATION_CANCELLED, MISSION), up.peer)]
        up.retries += 1
        return self._request(up, now)

    def next_deadline(self) -> float:
        return self.upload.deadline if self.upload else float("inf")

    # -- helpers
    @staticmethod
    def _ack(peer: Peer, result: int, mtype: int):
        return dialect.MAVLink_mission_ack_message(peer.sysid, peer.compid, result, mtype)

    def _request(self, up: _Upload, now: float) -> list:
        up.deadline = now + ITEM_TIMEOUT
        return [(dialect.MAVLink_mission_request_int_message(
            up.peer.sysid, up.peer.compid, up.expected, MISSION), up.peer)]

    # -- upload
    def _on_count(self, m, peer, now):
        mtype = getattr(m, "mission_type", MISSION)
        if mtype in (FENCE, RALLY):
            res = dialect.MAV_MISSION_ACCEPTED if m.count == 0 else dialect.MAV_MISSION_UNSUPPORTED
            return [(self._ack(peer, res, mtype), peer)]
        if mtype != MISSION:
            return [(self._ack(peer, dialect.MAV_MISSION_UNSUPPORTED, mtype), peer)]
        if self.upload and self.upload.peer != peer:
            return [(self._ack(peer, dialect.MAV_MISSION_DENIED, mtype), peer)]  # busy with another client
        if m.count > MAX_ITEMS:
            self.upload = None
            return [(self._ack(peer, dialect.MAV_MISSION_NO_SPACE, mtype), peer)]
        self.completed = None
        if m.count == 0:  # the spec: uploading an empty mission clears it
            self.upload = None
            self.store.clear()
            self.on_stored()
            return [(self._ack(peer, dialect.MAV_MISSION_ACCEPTED, mtype), peer)]
        self.upload = _Upload(peer, m.count, [None] * m.count)
        return self._request(self.upload, now)

    def _on_item(self, m, peer, now):
        mtype = getattr(m, "mission_type", MISSION)
        up = self.upload
        if up is None:
            c = self.completed
            if (c and c.peer == peer and now <= c.until and mtype == MISSION and m.seq == c.count - 1):
                return [(self._ack(peer, dialect.MAV_MISSION_ACCEPTED, MISSION), peer)]  # our ACK got lost
            return []  # stray item, no transfer: ignore as the spec's idle state does
        if peer != up.peer or mtype != MISSION:
            return []  # someone else's, or another plan type's late duplicate (QGC #10509)
        if m.seq != up.expected:
            return self._request(up, now)  # out of sequence or duplicate: drop, ask again
        item = MissionItem.from_message(m)
        result = validate(item)
        if result != dialect.MAV_MISSION_ACCEPTED:
            self.upload = None  # errors end the transfer; the old mission stays
            return [(self._ack(peer, result, MISSION), peer)]
        up.items[up.expected] = item
        up.expected += 1
        up.retries = 0
        if up.expected < up.count:
            return self._request(up, now)
        self.upload = None
        self.store.replace(up.items)
        self.completed = _Completed(peer, up.count, now + ACK_REPEAT_WINDOW)
        self.on_stored()
        return [(self._ack(peer, dialect.MAV_MISSION_ACCEPTED, MISSION), peer)]

    def _on_ack(self, m, peer, now):
        # the client ends a download with an ACK (nothing to do: downloads are stateless);
        # an error ACK from the uploader cancels its upload, as the spec allows
        up = self.upload
        if up and up.peer == peer and m.type != dialect.MAV_MISSION_ACCEPTED:
            self.upload = None
        return []

    # -- download
    def _on_request_list(self, m, peer, now):
        mtype = getattr(m, "mission_type", MISSION)
        if mtype in (FENCE, RALLY):
            return [(dialect.MAVLink_mission_count_message(peer.sysid, peer.compid, 0, mtype), peer)]
        if mtype != MISSION:
            return [(self._ack(peer, dialect.MAV_MISSION_UNSUPPORTED, mtype), peer)]
        return [(dialect.MAVLink_mission_count_message(
            peer.sysid, peer.compid, self.store.count, MISSION), peer)]

    def _on_request(self, m, peer, now):
        mtype = getattr(m, "mission_type", MISSION)
        if mtype != MISSION:  # fence and rally have no items to give
            return [(self._ack(peer, dialect.MAV_MISSION_INVALID_SEQUENCE, mtype), peer)]
        if not 0 <= m.seq < self.store.count:
            return [(self._ack(peer, dialect.MAV_MISSION_INVALID_SEQUENCE, MISSION), peer)]
        item = self.home_item() if m.seq == 0 else self.store.items[m.seq]
        return [(replace(item, seq=m.seq).message(peer, current=(m.seq == self.store.current)), peer)]

    # -- clear and current
    def _on_clear(self, m, peer, now):
        mtype = getattr(m, "mission_type", MISSION)
        if mtype in (MISSION, ALL):
            self.upload = None
            self.completed = None
            self.store.clear()
            self.on_stored()
        return [(self._ack(peer, dialect.MAV_MISSION_ACCEPTED, mtype), peer)]

    def _on_set_current(self, m, peer, now):
        return self.on_set_current(m.seq)

    _HANDLERS = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_ACK": _on_ack,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_CLEAR_ALL": _on_clear,
        "MISSION_SET_CURRENT": _on_set_current,
    }
    MESSAGES = tuple(_HANDLERS)
