"""The onboard companion: vehicle telemetry in, ET-GOA decisions out, reports to everyone.

Per step the vehicle sends ETGOA_SENSOR and its ETGOA_DETECTIONS (docs/mavlink.md). When a
step's frame is complete the companion estimates its position, builds the Observation the
shared core expects, and lets the core decide. A new goal becomes a new mission (upload,
make current, confirmed); every assessment becomes a STATUSTEXT line (relayed by the vehicle
to its ground stations), a zenoh `assessment` message and a log record. In lockstep the
step is acknowledged (ETGOA_STEP_ACK) only after all of that, so the vehicle's next step
sees exactly what an in-process run would.

The companion knows only what the vehicle reports plus the spec's goals, a-priori map and
assessment settings; it never reads the spec's events (the truth).

Link health (docs/architecture.md): the core decides each step once; what the step then asks
(mission, reports, arming, ack) is a `StepWork` finished after a link failure, not redone. A
vehicle whose clock or steps went back was restarted: a new episode from what it reports.
After a link loss the next frame decides between that and a resync of the same episode.

In real time the vehicle does not wait for us, so the one frame in which it reached its goal can
be missed (an outage over that step, or a companion started after it). Wherever frames may have
been missed (a gap in the steps, a restored link, a companion joining a vehicle on its way) the
companion asks the vehicle's own mission state (MISSION_CURRENT.mission_state) before acting: a
completed mission to a goal is a delivery, reported once, and the vehicle is left alone.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

from companion import feed_schema as fs
from companion import mission_client as mc
from companion.core import AssessmentRecord, Decision, new_core
from companion.position import PositionEstimator
from companion.report_text import detail_report, short_report
from companion.vehicle_link import LinkError, VehicleLink
from etgoa.mavlink import etgoa as mav
from etgoa.mavlink.modes import RoverMode
from etgoa.mavlink.statustext import statustext
from etgoa.model.agent_view import AgentView
from etgoa.model.geo import GridFrame
from etgoa.model.goals import delivered
from etgoa.model.hazards import KIND_NAME
from etgoa.model.observation import Observation
from etgoa.model.spec import Hazard

log = logging.getLogger("etgoa.companion")

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...
SCHEMA = 1
STALE_STEPS = 8  # frames this far from the current step are leftovers
ENDED = F.ETGOA_SENSOR_FLAGS_REACHED | F.ETGOA_SENSOR_FLAGS_BROKEN  # frames that carry their outcome
OVER = ENDED | F.ETGOA_SENSOR_FLAGS_EPISODE_OVER  # frames after which the vehicle drives no more
REORDER_MS = 500  # a frame whose vehicle clock lies this far behind the newest one seen: a rebooted vehicle


def severity_for(confidence: float) -> int:
    """INFO when delivery is likely, NOTICE about even, WARNING when unlikely."""
    if confidence >= 0.6:
        return mav.MAV_SEVERITY_INFO
    if confidence >= 0.4:
        return mav.MAV_SEVERITY_NOTICE
    return mav.MAV_SEVERITY_WARNING


@dataclass
class Frame:
    """One step's sensor frame being assembled from ETGOA_SENSOR + ETGOA_DETECTIONS."""

    sensor: object = None
    detections: dict = field(default_factory=dict)  # first index -> list of Hazard
    arrived: float = 0.0  # perf_counter when the datagram that completed the frame was read

    def complete(self) -> bool:
        return self.sensor is not None and sum(len(v) for v in self.detections.values()) >= self.sensor.n_detections

    def hazards(self) -> tuple[Hazard, ...]:
        """The step's detections; entries that were malformed (None) count for completeness only."""
        return tuple(h for first in sorted(self.detections) for h in self.detections[first] if h is not None)


def _mode_name(custom_mode) -> str:
    try:
        return RoverMode(custom_mode).name
    except ValueError:
        return str(custom_mode)


def _hazard(kind: int, x: float, y: float, r: float) -> Hazard | None:
    """One ETGOA_DETECTIONS entry, or None when its numbers cannot be a hazard (NaN, inf, r <= 0)."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(r) and r > 0):
        return None
    return Hazard(KIND_NAME.get(int(kind), "crater"), float(x), float(y), float(r))


def assessment_payload(vehicle: str, rec: AssessmentRecord, names, changed: bool) -> dict:
    return {"schema": SCHEMA, "vehicle": vehicle, "time": time.time(), "step": rec.step, "trigger": rec.trigger,
            "si": rec.si, "goals": [g.as_dict() for g in rec.goals], "chosen": names[rec.chosen],
            "previous": None if rec.previous is None else names[rec.previous], "goal_changed": changed,
            "rollouts": rec.rollouts, "rollout_steps": rec.steps, "compute_ms": rec.compute_ms}


@dataclass
class StepWork:
    """What one step's frame still asks of the companion, in order, each part once: make the
    decided goal the vehicle's mission, announce a goal change, report the assessment, start
    driving (an episode's first step), end the episode, publish telemetry, acknowledge (lockstep).

    Kept in `Companion.work` until done, so a link failure mid-way is finished, not repeated,
    when the vehicle answers again (the core has already decided; it must not decide twice).
    """

    obs: Observation
    dec: Decision | None
    lockstep: bool
    arrived: float  # perf_counter when the frame's last datagram was read
    previous: int | None = None  # the confirmed goal before this step's decision
    start: dict | None = None  # the `started` event's detail, on an episode's first step
    finish: bool = False
    recovered: bool = False  # finish as delivered: the vehicle's mission state says so, not this frame
    announced: bool = False
    reported: bool = False


class Companion:
    def __init__(self, view: AgentView, link: VehicleLink, vehicle_id: str, seed: int = 0,
                 strategy: str | None = None, feed=None, log_path: str | None = None, policies=None):
        from etgoa.model.policies import spec_policies

        self.view = view  # the agent's view of the mission: never the truth
        self.link = link
        self.vehicle_id = vehicle_id
        self.seed = seed
        self.feed = feed
        self.policies = spec_policies(view) if policies is None else policies
        self.strategy = strategy or view.assessment.strategy
        self.names = list(view.goal_table.names)
        self.frame = GridFrame.from_spec(view)
        self.home = self.frame.cell_to_latlon(*view.world.start)
        self.log_file = open(log_path, "a", buffering=1) if log_path else None  # line-buffered: flushed per record
        self.frames: dict[int, Frame] = {}
        self.core = None
        self.goal: int | None = None  # the goal the vehicle's mission is confirmed to drive to
        self.last_step = -1
        self.vehicle_ms: int | None = None  # newest ETGOA_SENSOR time_boot_ms of the vehicle's current boot
        self.work: StepWork | None = None  # the step being acted on (left over when the link failed mid-way)
        self.mission_item = None
        self.mission_state: int | None = None  # MISSION_CURRENT.mission_state, the latest seen
        self._goal_item_reached = False  # MISSION_ITEM_REACHED of our goal item since our last upload
        self._check_due = False  # frames were missed: ask the vehicle's mission state before the core acts
        self._checked_step = -1  # the frame whose step a resync has already checked
        self.malformed = 0  # messages dropped because their content made no sense
        self._delivered_goal: int | None = None  # the goal the vehicle completed its mission to, unseen by us
        self.last_decision: Decision | None = None
        self.last_confidence = None
        self.outcome: str | None = None
        self.final: Observation | None = None  # the observation that ended the episode
        self.decisions: list[dict] = []  # step, goal, trigger: for transport-equivalence checks
        self.goals_per_step: list[int] = []  # the decided goal at each step, as EpisodeResult.goals_per_step
        self.episodes = 0  # episodes started or resumed (a restarted vehicle starts a new one)
        self.vehicle_restarts = 0
        self._text_id = 0
        self._was_healthy = False
        self._resync_due = False
        self.step_times: list[float] = []  # per-step processing seconds (frame complete -> ack sent)
        # per step: (step, wall s, wall s until the ack's sendto, CPU s of this thread, assessed, goal changed)
        self.step_log: list[tuple] = []
        self._ack_at = 0.0  # perf_counter just before the latest ETGOA_STEP_ACK went to the socket
        self.mission_latency: list[tuple] = []  # (step, seconds from the frame's arrival to the mission confirmed)

    # ------------------------------------------------------------------ reporting
    def _event(self, kind: str, step=None, **detail) -> None:
        log.info("event %s %s", kind, detail)
        if self.feed:
            self.feed.publish_event(kind, {"schema": SCHEMA, "vehicle": self.vehicle_id, "time": time.time(),
                                           "step": step, "kind": kind, "detail": detail})

    def _statustext(self, severity: int, text: str) -> None:
        self._text_id = self._text_id % 65535 + 1
        for m in statustext(severity, text, self._text_id):
            self.link.send(m)

    def _report(self, rec: AssessmentRecord, changed: bool) -> None:
        g = rec.chosen_assessment
        self.last_confidence = g.confidence
        self._statustext(severity_for(g.confidence), short_report(rec, self.names))
        self._statustext(mav.MAV_SEVERITY_INFO, detail_report(rec))
        payload = assessment_payload(self.vehicle_id, rec, self.names, changed)
        if self.feed:
            self.feed.publish_assessment(payload)
        if self.log_file:
            self.log_file.write(fs.encode(payload) + "\n")  # strict JSON, numpy-safe, as published

    def _telemetry(self, obs: Observation, si: dict) -> None:
        if not self.feed:
            return
        lat, lon = self.frame.cell_to_latlon(obs.x, obs.y)
        self.feed.publish_telemetry({
            "schema": SCHEMA, "vehicle": self.vehicle_id, "time": time.time(), "step": obs.step, "x": obs.x,
            "y": obs.y, "lat": lat, "lon": lon, "craters": obs.craters, "dust": obs.dust, "hits": obs.hits, "si": si,
            "mode": _mode_name(self.link.vehicle.custom_mode),
            "mission_item": self.mission_item, "goal": None if self.goal is None else self.names[self.goal],
            "confidence": self.last_confidence})

    # ------------------------------------------------------------------ acting
    def _send_goal(self, goal: int, work: StepWork | None = None) -> None:
        """Make `goal` the vehicle's mission: upload [home, goal], then make item 1 current."""
        g = self.view.goals[goal]
        self._goal_item_reached = False
        mc.upload(self.link, mc.goal_mission(self.home, self.frame.cell_to_latlon(g.x, g.y)))
        mc.set_current(self.link, 1)
        self.mission_item = 1
        if work is not None:
            self.mission_latency.append((work.obs.step, time.perf_counter() - work.arrived))

    def _ensure_driving(self) -> None:
        if self.link.vehicle.custom_mode != RoverMode.AUTO:
            mc.set_mode(self.link, "AUTO")
        if not self.link.vehicle.armed:
            mc.arm(self.link)

    def _goal_of_mission(self, items) -> int | None:
        """The spec goal the vehicle's mission drives to (item 1 within reach of a goal), if any."""
        if len(items) < 2:
            return None
        x, y = self.frame.latlon_to_cell(items[1].lat, items[1].lon)
        return self.view.goal_table.resolve(x, y)  # the vehicle's own rule (sitl_sim.navigation)

    def _act(self, w: StepWork) -> None:
        """Carry out what `w` still asks (see StepWork); raises LinkError, leaving the rest for later."""
        self.work = w
        dec = w.dec
        if dec is not None:
            if dec.goal != self.goal:
                self._send_goal(dec.goal, w)
                self.goal = dec.goal
            if not w.announced:
                if w.previous is not None and dec.goal != w.previous:
                    self._event("goal_changed", dec.step, **{"from": self.names[w.previous], "to": self.names[dec.goal]})
                w.announced = True
            if dec.assessment is not None and not w.reported:
                self._report(dec.assessment, dec.changed)
                w.reported = True
        if w.start is not None:
            self._ensure_driving()
            self._event("started", w.obs.step, goal=self.names[self.goal], **w.start)
            w.start = None
        if w.finish:
            self._finish(w.obs, w.recovered)
            w.finish = False
        self._telemetry(w.obs, self.last_decision.si if self.last_decision else {})
        if w.lockstep:
            self._ack(w.obs.step)
        self.work = None

    # ------------------------------------------------------------------ per step
    def _observation(self, fr: Frame) -> Observation:
        s = fr.sensor
        in_dust = bool(s.flags & F.ETGOA_SENSOR_FLAGS_IN_DUST)
        x, y = self.position.update(s.x, s.y, in_dust)
        return Observation(step=s.step, x=x, y=y, craters=s.craters, dust=s.dust, hits=s.hits, in_dust=in_dust,
                           crater_hit=bool(s.flags & F.ETGOA_SENSOR_FLAGS_CRATER_HIT), detections=fr.hazards(),
                           reached=bool(s.flags & F.ETGOA_SENSOR_FLAGS_REACHED),
                           broken=bool(s.flags & F.ETGOA_SENSOR_FLAGS_BROKEN))

    def _start(self, obs: Observation, resume: bool, mission_goal: int | None) -> tuple[Decision, dict]:
        """An episode's first frame: assess from scratch (t = 0) or resume a vehicle already on its way
        (`mission_goal`: the goal of the mission read back from it)."""
        self.core = new_core(self.view, self.policies, self.strategy, self.seed)
        self.episodes += 1
        self.decisions, self.goals_per_step = [], []
        known = self.view.known_map(self.seed)
        self.goal = mission_goal
        dec = self.core.reset(obs, known, trigger="resume" if resume else "initial", goal=mission_goal)
        detail = {"resumed": resume, "mission_goal": None if mission_goal is None else self.names[mission_goal],
                  "strategy": self.strategy, "episode": self.episodes, "vehicle_restarts": self.vehicle_restarts}
        return dec, detail

    def _ack(self, step: int) -> None:
        sysid, comp = self.link.target
        self._ack_at = time.perf_counter()
        self.link.send(mav.MAVLink_etgoa_step_ack_message(sysid, comp, step))

    # ------------------------------------------------------------------ the vehicle's own mission state
    def _mission_complete(self) -> bool:
        """Is the vehicle's mission complete? Asked now (MISSION_CURRENT); raises LinkError."""
        m = mc.mission_current(self.link)
        self.mission_item, self.mission_state = m.seq, getattr(m, "mission_state", 0)
        if self.mission_state == mav.MISSION_STATE_UNKNOWN:  # a vehicle that does not report it
            return self._goal_item_reached
        return self.mission_state == mav.MISSION_STATE_COMPLETE

    def _delivered_meanwhile(self) -> int | None:
        """After missed frames: the goal the vehicle completed its mission to meanwhile, else None.

        Complete means the vehicle reached the mission's last item, our goal (docs/mavlink.md:
        MISSION_ITEM_REACHED, then MISSION_CURRENT COMPLETE, then HOLD); the mission is read back
        so the goal is the one the vehicle drove to. Raises LinkError.
        """
        if not self._mission_complete():
            return None
        return self._goal_of_mission(mc.download(self.link))

    def _read_vehicle(self) -> tuple[int | None, bool]:
        """A companion meeting a vehicle on its way or done: (the goal of its mission, mission complete)."""
        goal, complete = None, False
        try:
            complete = self._mission_complete()
        except LinkError as e:
            log.warning("mission state: %s", e)
            complete = self.mission_state == mav.MISSION_STATE_COMPLETE  # the stream's, if one came
        try:
            goal = self._goal_of_mission(mc.download(self.link))
        except LinkError as e:
            log.warning("resume: %s", e)
        return goal, complete

    def _check_missed(self) -> bool:
        """Frames were missed (real time): before the core acts again, ask whether the vehicle
        delivered meanwhile (sets `_delivered_goal`). False when it cannot be asked now (the link is
        down): the frame in hand is then left unhandled, and the next one asks again."""
        self._check_due = True
        if not self.link.healthy():
            return False
        try:
            self._delivered_goal = self._delivered_meanwhile()
        except LinkError as e:
            log.warning("mission state after missed frames: %s", e)
            return False
        self._check_due = False
        return True

    def _drop_work(self) -> None:
        """The vehicle has finished: what an interrupted step still asked (mission, driving) is void."""
        if self.work is not None:
            log.warning("step %d: the vehicle has finished; its pending actions are dropped", self.work.obs.step)
            self.work = None

    def _on_frame(self, fr: Frame) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        s = fr.sensor
        if self.core is None:
            self.position = PositionEstimator(s.x, s.y, self.view.vehicle.dust_position_noise_m
                                              / self.view.world.cell_size_m, self.view.world.width,
                                              self.view.world.height)
        obs = self._observation(fr)
        ended = obs.reached or obs.broken
        over = ended or bool(s.flags & F.ETGOA_SENSOR_FLAGS_EPISODE_OVER)
        lockstep = bool(s.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP)
        w = StepWork(obs, None, lockstep, fr.arrived or t0, previous=self.goal)
        if self.core is None:
            resume = s.step > 0 or self.link.vehicle.armed
            mission_goal, complete = self._read_vehicle() if (over or resume) else (None, False)
            delivered = complete and mission_goal is not None
            if over or delivered:
                # over, or delivered before we came: report it from what the vehicle says, never re-task it
                self.goal = mission_goal
                w.finish = True
                w.recovered = delivered and not ended
            else:
                w.dec, w.start = self._start(obs, resume, mission_goal)
                w.previous = self.goal  # the goal of the mission found on the vehicle (resume), or None
        elif ended:
            w.finish = True
        else:
            missed = not lockstep and (self._check_due or (s.step > self.last_step + 1 and s.step != self._checked_step))
            if missed and self._delivered_goal is None and not self._check_missed():
                return  # cannot ask the vehicle now: not a frame to decide on
            if self._delivered_goal is not None:
                self.goal = self._delivered_goal
                w.finish = w.recovered = True
            else:
                w.dec = self.core.update(obs)
                w.finish = over
        if w.dec is not None:
            self.last_decision = w.dec
            self.goals_per_step.append(w.dec.goal)
            if w.dec.assessment is not None:
                self.decisions.append({"step": w.dec.step, "goal": self.names[w.dec.goal], "trigger": w.dec.trigger})
        self.last_step = s.step
        self._act(w)
        t1 = time.perf_counter()
        self.step_times.append(t1 - t0)
        before_ack = (self._ack_at if w.lockstep and self._ack_at >= t0 else t1) - t0
        self.step_log.append((s.step, t1 - t0, before_ack, time.thread_time() - c0, bool(w.dec and w.dec.assessment),
                              w.previous != self.goal))

    def _finish(self, obs: Observation, recovered: bool = False) -> None:
        """The episode's end, reported once. `recovered`: delivered by the vehicle's mission state,
        in a frame we did not see, so `obs` is a later one and the text says `by t=`."""
        self.final = obs
        goal = "?" if self.goal is None else self.names[self.goal]
        detail = {"goal": None if self.goal is None else self.names[self.goal], "hits": obs.hits}
        if recovered:
            self.outcome = "delivered"
            detail["recovered"] = True
            self._statustext(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {goal} by t={obs.step}")
        elif delivered(obs.reached, obs.broken, obs.step, self.view.episode.delivery_budget):
            self.outcome = "delivered"
            self._statustext(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {goal} t={obs.step}")
        elif obs.broken:
            self.outcome = "broken"
            self._statustext(mav.MAV_SEVERITY_CRITICAL, f"ETGOA broken after {obs.hits} hits t={obs.step}")
        else:
            self.outcome = "not_delivered"
            self._statustext(mav.MAV_SEVERITY_WARNING, f"ETGOA episode over, not delivered t={obs.step}")
        self._event(self.outcome if self.outcome != "not_delivered" else "stopped", obs.step, **detail)

    def _classify(self, m) -> str:
        """new | resend | duplicate | restart, for an ETGOA_SENSOR, from its step and the vehicle's clock.

        Within one boot the vehicle's time_boot_ms only grows, and it republishes only its
        current step. So a frame whose clock lies well behind the newest one seen comes from a
        rebooted vehicle; a frame of an earlier step with a newer clock means the vehicle started
        a new episode; an earlier step with an older clock is a late duplicate.
        """
        if self.vehicle_ms is not None and m.time_boot_ms + REORDER_MS < self.vehicle_ms:
            return "restart"
        if self.last_step < 0 or m.step > self.last_step:
            return "new"
        if m.step == self.last_step:
            return "resend"
        if self.vehicle_ms is not None and m.time_boot_ms > self.vehicle_ms:
            return "restart"
        return "duplicate"

    def _vehicle_restarted(self, m) -> None:
        """The vehicle rebooted (or began a new episode): a new episode from what it reports now."""
        log.warning("vehicle restarted (step %d -> %d, clock %s -> %d ms): starting a new episode",
                    self.last_step, m.step, self.vehicle_ms, m.time_boot_ms)
        self.vehicle_restarts += 1
        self.frames.clear()
        self.core = self.work = self.vehicle_ms = self.goal = self.mission_item = None
        self.last_decision = self.last_confidence = self.mission_state = self._delivered_goal = None
        self.last_step = self._checked_step = -1
        self._check_due = self._goal_item_reached = False
        self._resync_due = False  # nothing to resync: the new episode starts from scratch
        self._statustext(mav.MAV_SEVERITY_NOTICE, "ETGOA vehicle restarted: new episode")

    def _on_message(self, m) -> None:
        t = m.get_type()
        if t == "ETGOA_SENSOR":
            if not (math.isfinite(m.x) and math.isfinite(m.y)):
                self.malformed += 1  # a position no filter can use: drop the frame, never the process
                log.warning("ETGOA_SENSOR step %s from system %s: non-finite position, dropped", m.step,
                            m.get_srcSystem())
                return
            kind = self._classify(m)
            if kind == "duplicate":
                return
            if kind == "restart":
                self._vehicle_restarted(m)
            self.vehicle_ms = m.time_boot_ms if self.vehicle_ms is None else max(self.vehicle_ms, m.time_boot_ms)
            if self._resync_due:
                self._resync(m)
            if kind == "resend":
                if self._delivered_goal is not None:
                    self._on_frame(Frame(sensor=m))  # delivered meanwhile, says the vehicle: end with this frame
                    return
                if self.work is not None:
                    self._act(self.work)  # finish what a link failure interrupted (it acks at the end)
                elif m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP:
                    self._ack(m.step)  # our ack was lost: the vehicle still waits
                return
            self.frames.setdefault(m.step, Frame()).sensor = m
        elif t == "ETGOA_DETECTIONS":
            if self.last_step >= 0 and m.step <= self.last_step:
                return  # detections of a step already handled (a republished frame)
            self.frames.setdefault(m.step, Frame()).detections[m.first] = [
                _hazard(m.kind[i], m.x[i], m.y[i], m.radius[i]) for i in range(min(m.count, 16))]
        elif t == "MISSION_CURRENT":
            self.mission_item = m.seq
            self.mission_state = getattr(m, "mission_state", 0)
            return
        elif t == "MISSION_ITEM_REACHED":
            if m.seq == 1 and m.get_srcComponent() == self.link.target[1]:
                self._goal_item_reached = True  # our missions are [home, goal]: item 1 is the goal
            return
        else:
            return
        for step in sorted(self.frames):
            fr = self.frames[step]
            if fr.complete():
                del self.frames[step]
                fr.arrived = getattr(m, "_etgoa_rx", 0.0)
                self._on_frame(fr)
                if self.outcome:
                    return
        newest = max(self.frames, default=0)
        for step in [st for st in self.frames if st < newest - STALE_STEPS]:
            del self.frames[step]  # incomplete leftovers of lost datagrams

    # ------------------------------------------------------------------ health and main loop
    def _check_link(self) -> None:
        healthy = self.link.healthy()
        if self._was_healthy and not healthy:
            # link events are not tied to a step (docs/feed.md): the last step handled goes in the detail
            self._event("link_lost", None, last_step=self.last_step,
                        since_s=round(time.monotonic() - self.link.vehicle.last_heartbeat, 2))
        elif healthy and not self._was_healthy and self.core is not None:
            self._event("link_restored", None, last_step=self.last_step)
            self._statustext(mav.MAV_SEVERITY_NOTICE, "ETGOA link restored")
            # Resync with the vehicle's next frame, which tells whether it is the same episode
            # (resync: our mission, AUTO, armed) or a restarted vehicle (a new episode).
            self._resync_due = True
        self._was_healthy = healthy

    def _resync(self, m) -> None:
        """After a link loss: the vehicle must drive our goal, in AUTO, armed; then finish the step in hand.

        `m` is the vehicle's first frame since. In real time the vehicle may have finished while we
        were cut off (its frame says over, or its mission is complete): then nothing is driven and
        the frame, or the mission state, ends the episode. Lockstep waits for us: resync as ever.
        """
        self._resync_due = False
        if self.outcome or self.core is None:
            return
        realtime = not m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP
        try:
            if realtime:
                if not m.flags & ENDED:
                    self._delivered_goal = self._delivered_meanwhile()
                    self._check_due, self._checked_step = False, m.step
                if m.flags & OVER or self._delivered_goal is not None:
                    self._drop_work()
                    return
            target = self.core.goal  # the latest decision (confirmed or not)
            if self._goal_of_mission(mc.download(self.link)) != target:
                self._send_goal(target)
            self.goal = target
            self._ensure_driving()
            if self.work is not None:
                self._act(self.work)
        except LinkError as e:
            log.warning("resync: %s", e)
            self._resync_due = True  # again with the next frame
            self._check_due = self._check_due or realtime

    def run(self, timeout_s: float = 30.0, linger_s: float = 0.5, stop=None) -> str:
        """Run until the episode is over (or `stop()`); returns the outcome."""
        self.link.wait_autopilot(timeout_s)
        self._was_healthy = True
        while self.outcome is None and not (stop and stop()):
            m = self.link.next_message(0.05)
            self._check_link()
            if m is None:
                continue
            try:
                self._on_message(m)
            except LinkError as e:
                log.warning("%s", e)  # the vehicle went silent mid-transaction; link health takes over
            except (ValueError, TypeError, IndexError, KeyError, OverflowError) as e:
                # a message that decoded but makes no sense: count it and go on, never crash
                self.malformed += 1
                log.warning("%s from system %s dropped: %s: %s", m.get_type(), m.get_srcSystem(),
                            type(e).__name__, e)
        end = time.monotonic() + linger_s
        while time.monotonic() < end:  # let the last acks, texts and feed messages out
            m = self.link.next_message(0.02)
            if m is not None and m.get_type() == "ETGOA_SENSOR" and m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP:
                self._ack(m.step)
        return self.outcome or "stopped"

    def summary(self) -> dict:
        """The episode as `EpisodeResult.summary()` reports it in-process (for equivalence checks)."""
        f = self.final
        return {"seed": self.seed, "strategy": self.strategy, "delivered": self.outcome == "delivered",
                "broken": bool(f and f.broken), "steps": f.step if f else self.last_step, "hits": f.hits if f else None,
                "goal": None if self.goal is None else self.names[self.goal], "assessments": len(self.decisions),
                "trigger_steps": [d["step"] for d in self.decisions],
                "goals_chosen": [d["goal"] for d in self.decisions], "goals_per_step": list(self.goals_per_step),
                "episodes": self.episodes, "vehicle_restarts": self.vehicle_restarts}

    def close(self) -> None:
        if self.log_file:
            self.log_file.close()
