"""Flying the stored mission in AUTO: which item is current, and what reaching it leads to.

sitl_sim.services.mission moves plans in and out of the MissionStore; this is the other half
of the mission service, the part ArduPilot calls mission execution. Only positional items
are driven to: a grid rover has nothing to do for DO_/CONDITION_ items, so they are
skipped (docs/mavlink.md). Reaching the last item completes the mission and holds.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect
from etgoa_msgs.mavlink.modes import RoverMode
from sitl_sim.services.mission import MissionItem, MissionStore

S = dialect


class MissionRun:
    def __init__(self, autopilot, store: MissionStore, nav, outbox, announce):
        self.ap = autopilot
        self.store = store
        self.nav = nav
        self.outbox = outbox
        self.announce = announce  # msg id -> sent to every link, built from the vehicle's state
        self.complete = False

    def rewind(self) -> None:
        """A new episode flies the kept mission from item 1."""
        self.complete = False
        self.store.current = 1 if self.store.has_mission else 0

    def target(self):
        """(world target or None, label) of the current item while the mission runs."""
        if not self.store.has_mission or self.complete:
            return None, ""
        item = self.store.items[self.store.current]
        if item.is_positional:
            return self.nav.resolve(self.nav.item_cell(item, self.ap.home_cell)), f"waypoint {self.store.current}"
        return None, ""

    def report(self) -> tuple[int, int, int, int]:
        """MISSION_CURRENT's seq, total, mission_state and mission_mode."""
        if self.store.has_mission:
            total = self.store.last_seq
            state = (S.MISSION_STATE_COMPLETE if self.complete else
                     S.MISSION_STATE_ACTIVE if (self.ap.mode == RoverMode.AUTO and self.ap.armed) else
                     S.MISSION_STATE_PAUSED if self.store.current > 1 else S.MISSION_STATE_NOT_STARTED)
        else:
            total, state = 65535, S.MISSION_STATE_NO_MISSION
        mmode = 1 if self.ap.mode == RoverMode.AUTO else 2  # 1 in mission mode, 2 suspended
        return self.store.current, total, state, mmode

    def activate(self, seq: int) -> None:
        """Make `seq` the current item, skipping items the rover does not drive to; finish at the end."""
        items = self.store.items
        while seq <= self.store.last_seq and not items[seq].is_positional:
            seq += 1
        if seq > self.store.last_seq:
            self.complete = True
            self.announce(S.MAVLINK_MSG_ID_MISSION_CURRENT)
            self.outbox.text(S.MAV_SEVERITY_INFO, "Mission complete")
            self.ap.set_mode(RoverMode.HOLD)
            return
        self.store.current = seq
        self.announce(S.MAVLINK_MSG_ID_MISSION_CURRENT)
        target = self.nav.resolve(self.nav.item_cell(items[seq], self.ap.home_cell))
        # A plain cell already in reach is reached at once. A spec goal is reached only by a
        # world step, exactly as in-process, so re-targeting a goal the rover stands near
        # cannot end the mission without the step that reports it.
        if not isinstance(target, int) and self.ap.at(target):
            self.ap.on_reached(target, f"waypoint {seq}")

    def item_reached(self) -> None:
        self.outbox.send(dialect.MAVLink_mission_item_reached_message(self.store.current))
        self.activate(self.store.current + 1)

    def enter_auto(self, was_auto: bool) -> None:
        """AUTO was selected: a finished (or never started) mission restarts, a paused one resumes."""
        if self.complete or self.store.current < 1:
            self.complete = False
            self.activate(1)
        elif not was_auto:
            self.activate(self.store.current)

    # -- what commands ask of it
    def start(self, first: int, last: int) -> int:
        if not self.store.has_mission:
            self.outbox.text(S.MAV_SEVERITY_WARNING, "Mission start refused: no mission")
            return S.MAV_RESULT_FAILED
        self.complete = False
        self.store.current = first if 1 <= first <= self.store.last_seq else 1
        if self.ap.mode == RoverMode.AUTO:
            self.activate(self.store.current)
            return S.MAV_RESULT_ACCEPTED
        return self.ap.set_mode(RoverMode.AUTO)

    def set_current(self, seq: int, reset: bool) -> int:
        if not self.store.has_mission:
            self.outbox.text(S.MAV_SEVERITY_WARNING, "Set current item refused: no mission")
            return S.MAV_RESULT_DENIED
        if seq == -1:
            seq = 1 if reset else self.store.current
        seq = max(seq, 1)  # item 0 is home, never flown
        if seq > self.store.last_seq:
            self.outbox.text(S.MAV_SEVERITY_WARNING, f"Set current item refused: no item {seq}")
            return S.MAV_RESULT_DENIED
        self.complete = False
        self.store.current = seq
        if self.ap.mode == RoverMode.AUTO:
            self.activate(seq)
        else:
            self.announce(S.MAVLINK_MSG_ID_MISSION_CURRENT)
        return S.MAV_RESULT_ACCEPTED

    # -- MissionProtocol's callbacks
    def home_item(self) -> MissionItem:
        frame = self.nav.frame
        lat, lon = frame.cell_to_e7(*self.ap.home_cell)
        return MissionItem(0, S.MAV_FRAME_GLOBAL_INT, S.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat, lon,
                           frame.origin_alt_m)

    def on_stored(self) -> None:
        self.complete = False
        if self.ap.mode == RoverMode.AUTO:
            if self.store.has_mission:
                self.activate(1)
            else:
                self.ap.set_mode(RoverMode.HOLD)
        self.announce(S.MAVLINK_MSG_ID_MISSION_CURRENT)

    def on_set_current(self, seq: int) -> list:
        self.set_current(seq, False)  # MISSION_SET_CURRENT: answered by MISSION_CURRENT or STATUSTEXT
        return []
