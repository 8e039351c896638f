"""Which message goes where: one handler per MAVLink message type the companion listens to.

Per step the vehicle sends ETGOA_SENSOR and its ETGOA_DETECTIONS (docs/mavlink.md); a vehicle
that sends no ETGOA frames gets the companion's own steps from its position reports
(own_steps.py). A sensor frame is first admitted (intake.py: ranges, the autopilot, a second
frame bearing out the first, restarts), then assembled with its detections; each frame it
completes goes to the episode run. Heartbeats and the mission messages only update what the
companion knows of the vehicle. A sensing source that reads MAVLink itself (OBSTACLE_DISTANCE,
companion/sensing/obstacle.py) is handed the types it names, from the vehicle's system.
Everything else is ignored.
"""
from __future__ import annotations

from companion.live import plausibility as pl
from companion.live.frames import ENDED, Frame, FrameKind, hazard
from companion.live.steps import POSITION_TYPES
from companion.vehicle_link import AUTOPILOT_COMPID
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.received import Received

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...


class Router:
    def __init__(self, run, intake, steps, mission, actions, resync, limits, link, operator, streams=None):
        self.run = run
        self.intake = intake
        self.steps = steps
        self.mission = mission
        self.actions = actions
        self.resync = resync
        self.limits = limits
        self.link = link
        self.operator = operator
        self.streams = streams  # which requested streams arrive (companion/streams.py)
        self.sensing_types = frozenset(steps.sensing.messages)  # what the sensing source reads itself
        # each handler returns True when the message may have completed a frame
        self.handlers = {"ETGOA_SENSOR": self._sensor, "ETGOA_DETECTIONS": self._detections,
                         "HEARTBEAT": self._heartbeat, "MISSION_CURRENT": self._mission_current,
                         "MISSION_ITEM_REACHED": self._item_reached, "COMMAND_LONG": self._command,
                         "COMMAND_ACK": self._command_ack,
                         "MISSION_COUNT": self._readback, "MISSION_ITEM_INT": self._readback,
                         **{t: self._position for t in POSITION_TYPES}}

    def on_message(self, rec: Received) -> None:
        # frames it completes come from the episode it arrived in: after a restart it proves, the
        # new episode's first frame is handled with the vehicle's next message
        m = rec.msg
        ep = self.run.ep
        if self.streams is not None and m.get_srcComponent() == AUTOPILOT_COMPID:
            self.streams.note(m.get_type())
        if m.get_type() in self.sensing_types and m.get_srcSystem() == self.link.target[0]:
            self.steps.sensing.on_message(m)  # before the handler: a sweep precedes the frame it serves
        handler = self.handlers.get(m.get_type())
        if handler is None or not handler(ep, m):
            return
        for fr in ep.frames.complete():
            why = pl.detections_disagree(fr.sensor, fr.hazards()) if fr.needs_detections else None
            if why:  # a lockstep vehicle republishes the step's bundle while it waits for our ack
                self.intake.reject("implausible", fr.sensor, why)
                continue
            fr.arrived = rec.arrived  # when the link read it: the latency figures start here
            self.run.on_frame(fr)
            if self.run.ep.outcome:
                return
        ep.frames.prune()

    def on_sensor(self, m) -> bool:
        """An ETGOA_SENSOR (or an own step shaped like one); True when it may have completed a frame."""
        kind, restarted = self.intake.admit(self.run.ep, m)
        if kind is None:
            return False
        if restarted:
            self.run.restart(kind, m)
        ep = self.run.ep
        ep.note_clock(m.time_boot_ms)
        if ep.resync_due:
            self.resync.with_frame(ep, m)
        if kind == FrameKind.REPUBLISH:
            if ep.delivered_goal is not None:
                self.run.on_frame(Frame(sensor=m))  # delivered meanwhile, says the vehicle: end with this frame
            elif ep.work is not None:
                self.actions.act(ep, ep.work)  # finish what a link failure interrupted (it acks at the end)
            else:
                # a disarmed vehicle takes no steps, but republishes: the operator's hand shows here too
                self.operator.heed(ep, ep.last_step, bool(m.flags & ENDED))
                if self.actions.authority.takeover_due and ep.core is not None:
                    self.operator.take_over(ep, self.actions.send_goal)
                if m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP:
                    self.actions.ack(m.step)  # our ack was lost: the vehicle still waits
            return False
        ep.frames.sensor(m, self.steps.frame_detections)
        return True

    def _sensor(self, ep, m) -> bool:
        self.steps.dialect_seen = True
        return self.on_sensor(m)

    def _position(self, ep, m) -> bool:
        if m.get_srcComponent() != AUTOPILOT_COMPID:
            return False
        own = self.steps.own_frame(m, ep.goal, self.link.vehicle.armed, self.link.target[0])
        return own is not None and self.on_sensor(own)

    def _detections(self, ep, m) -> bool:
        if not self.steps.frame_detections:
            return False  # the hazards come from another source
        if ep.last_step >= 0 and m.step <= ep.last_step:
            return False  # detections of a step already handled (a republished frame)
        if not 0 <= m.step <= self.limits.max_step:
            self.intake.reject("malformed", m, f"step {m.step} outside the episode")
            return False
        ep.frames.detections(m.step, m.first, [hazard(m.kind[i], m.x[i], m.y[i], m.radius[i], self.limits.max_radius)
                                               for i in range(min(m.count, 16))])
        return True

    def _heartbeat(self, ep, m) -> bool:
        if m.get_srcComponent() == AUTOPILOT_COMPID:
            self.mission.note_autopilot(m.autopilot)  # how its modes are spelled (mission.py)
        return False

    def _mission_current(self, ep, m) -> bool:
        if m.get_srcComponent() == AUTOPILOT_COMPID:
            ep.note_mission_current(m.seq, getattr(m, "mission_state", 0))
        return False

    def _command(self, ep, m) -> bool:
        """A COMMAND_LONG to the companion (the operator's acknowledgement, authority.py): answered
        with COMMAND_ACK; an accepted one makes the vehicle drive at once."""
        if (m.target_system, m.target_component) != (self.link.target[0], self.link.link.compid):
            return False
        result = self.operator.on_command(ep, m)
        self.operator.ack(m, result)
        if result == mav.MAV_RESULT_ACCEPTED and self.actions.authority.takeover_due:
            self.operator.take_over(ep, self.actions.send_goal)
        return False

    def _command_ack(self, ep, m) -> bool:
        if self.streams is not None and m.get_srcComponent() == AUTOPILOT_COMPID:
            self.streams.on_ack(m)  # the answers to our stream requests, which nobody waits for
        return False

    def _readback(self, ep, m) -> bool:
        self.mission.readback.on_message(m, self.link.clock())  # the operator's periodic read-back
        return False

    def _item_reached(self, ep, m) -> bool:
        if m.seq == 1 and m.get_srcComponent() == self.link.target[1]:
            ep.note_goal_item_reached()  # our missions are [home, goal]: item 1 is the goal
        return False
