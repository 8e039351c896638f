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
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from sitl_sim.geo import GridFrame
from sitl_sim.hazards import KIND_NAME
from sitl_sim.mavlink import etgoa as mav
from sitl_sim.mavlink.statustext import statustext
from sitl_sim.spec import Hazard, MissionSpec
from sitl_sim.world import Observation, known_map

from . import mission_client as mc
from .core import AssessmentRecord, Decision
from .episode import new_core
from .position import PositionEstimator
from .report_text import detail_report, short_report
from .vehicle_link import LinkError, VehicleLink

log = logging.getLogger("etgoa.companion")

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...
MODE_NAME = {v: k for k, v in mc.ROVER_MODE.items()}
SCHEMA = 1
STALE_STEPS = 8  # frames this far from the current step are leftovers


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

    def complete(self) -> bool:
        return self.sensor is not None and sum(len(v) for v in self.detections.values()) >= self.sensor.n_detections

    def hazards(self) -> tuple[Hazard, ...]:
        return tuple(h for first in sorted(self.detections) for h in self.detections[first])


def assessment_payload(vehicle: str, rec: AssessmentRecord, names, changed: bool) -> dict:
    return {"schema": SCHEMA, "vehicle": vehicle, "time": time.time(), "step": rec.step, "trigger": rec.trigger,
            "si": rec.si, "goals": [g.as_dict() for g in rec.goals], "chosen": names[rec.chosen],
            "previous": None if rec.previous is None else names[rec.previous], "goal_changed": changed,
            "rollouts": rec.rollouts, "rollout_steps": rec.steps, "compute_ms": rec.compute_ms}


class Companion:
    def __init__(self, spec: MissionSpec, link: VehicleLink, vehicle_id: str, seed: int = 0,
                 strategy: str | None = None, feed=None, log_path: str | None = None, policies=None):
        from sitl_sim.policies import spec_policies

        self.spec = spec
        self.link = link
        self.vehicle_id = vehicle_id
        self.seed = seed
        self.feed = feed
        self.policies = spec_policies(spec) if policies is None else policies
        self.strategy = strategy or spec.assessment.strategy
        self.names = [g.name for g in spec.goals]
        self.frame = GridFrame.from_spec(spec)
        self.home = self.frame.cell_to_latlon(*spec.world.start)
        self.log_file = open(log_path, "a", buffering=1) if log_path else None  # line-buffered: flushed per record
        self.frames: dict[int, Frame] = {}
        self.core = None
        self.goal: int | None = None
        self.last_step = -1
        self.mission_item = None
        self.last_decision: Decision | None = None
        self.last_confidence = None
        self.outcome: str | None = None
        self.final: Observation | None = None  # the observation that ended the episode
        self.decisions: list[dict] = []  # step, goal, trigger: for transport-equivalence checks
        self._text_id = 0
        self._was_healthy = False
        self.step_times: list[float] = []  # per-step processing seconds (frame complete -> ack sent)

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
            self.log_file.write(json.dumps(payload) + "\n")

    def _telemetry(self, obs: Observation, si: dict) -> None:
        if not self.feed:
            return
        lat, lon = self.frame.cell_to_latlon(obs.x, obs.y)
        self.feed.publish_telemetry({
            "schema": SCHEMA, "vehicle": self.vehicle_id, "time": time.time(), "step": obs.step, "x": obs.x,
            "y": obs.y, "lat": lat, "lon": lon, "craters": obs.craters, "dust": obs.dust, "hits": obs.hits, "si": si,
            "mode": MODE_NAME.get(self.link.vehicle.custom_mode, str(self.link.vehicle.custom_mode)),
            "mission_item": self.mission_item, "goal": None if self.goal is None else self.names[self.goal],
            "confidence": self.last_confidence})

    # ------------------------------------------------------------------ acting
    def _send_goal(self, goal: int) -> None:
        """Make `goal` the vehicle's mission: upload [home, goal], then make item 1 current."""
        g = self.spec.goals[goal]
        mc.upload(self.link, mc.goal_mission(self.home, self.frame.cell_to_latlon(g.x, g.y)))
        mc.set_current(self.link, 1)
        self.mission_item = 1

    def _ensure_driving(self) -> None:
        if self.link.vehicle.custom_mode != mc.ROVER_MODE["AUTO"]:
            mc.set_mode(self.link, "AUTO")
        if not self.link.vehicle.armed:
            mc.arm(self.link)

    def _goal_of_mission(self, items) -> int | None:
        """The spec goal the vehicle's mission drives to (item 1 within reach of a goal), if any."""
        if len(items) < 2:
            return None
        x, y = self.frame.latlon_to_cell(items[1].lat, items[1].lon)
        for i, g in enumerate(self.spec.goals):
            if np.hypot(g.x - x, g.y - y) <= self.spec.world.reach_radius:
                return i
        return None

    def _apply(self, dec: Decision) -> None:
        if dec.assessment is not None:
            self.decisions.append({"step": dec.step, "goal": self.names[dec.goal], "trigger": dec.trigger})
        if dec.goal != self.goal:
            previous = self.goal
            self._send_goal(dec.goal)
            self.goal = dec.goal
            if previous is not None:
                self._event("goal_changed", dec.step, previous=self.names[previous], goal=self.names[dec.goal])
        if dec.assessment is not None:
            self._report(dec.assessment, dec.changed)

    # ------------------------------------------------------------------ per step
    def _observation(self, fr: Frame) -> Observation:
        s = fr.sensor
        in_dust = bool(s.flags & F.ETGOA_SENSOR_FLAGS_IN_DUST)
        x, y = self.position.update(s.x, s.y, in_dust)
        return Observation(step=s.step, x=x, y=y, craters=s.craters, dust=s.dust, hits=s.hits, in_dust=in_dust,
                           crater_hit=bool(s.flags & F.ETGOA_SENSOR_FLAGS_CRATER_HIT), detections=fr.hazards(),
                           reached=bool(s.flags & F.ETGOA_SENSOR_FLAGS_REACHED),
                           broken=bool(s.flags & F.ETGOA_SENSOR_FLAGS_BROKEN))

    def _start(self, obs: Observation, resume: bool) -> None:
        """First frame: assess from scratch (t = 0) or resume a vehicle already on its way."""
        self.core = new_core(self.spec, self.policies, self.strategy, self.seed)
        known = known_map(self.spec, self.seed)
        current_goal = None
        if resume:
            try:
                current_goal = self._goal_of_mission(mc.download(self.link))
            except LinkError as e:
                log.warning("resume: %s", e)
        self.goal = current_goal
        dec = self.core.reset(obs, known, trigger="resume" if resume else "initial", goal=current_goal)
        self._apply(dec)
        self._ensure_driving()
        self._event("started", obs.step, resumed=resume, goal=self.names[self.goal], strategy=self.strategy)
        self.last_decision = dec

    def _ack(self, step: int) -> None:
        sysid, comp = self.link.target
        self.link.send(mav.MAVLink_etgoa_step_ack_message(sysid, comp, step))

    def _on_frame(self, fr: Frame) -> None:
        t0 = time.perf_counter()
        s = fr.sensor
        lockstep = bool(s.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP)
        if self.core is not None and s.step < self.last_step:
            # the vehicle's clock went back: it restarted; start over from what it reports now
            log.warning("vehicle step went back from %d to %d: restarting the assessment", self.last_step, s.step)
            self.core = None
        if self.core is None:
            self.position = PositionEstimator(s.x, s.y, self.spec.vehicle.dust_position_noise_m
                                              / self.spec.world.cell_size_m, self.spec.world.width,
                                              self.spec.world.height)
        obs = self._observation(fr)
        over = obs.reached or obs.broken or bool(s.flags & F.ETGOA_SENSOR_FLAGS_EPISODE_OVER)
        if self.core is None:
            if over:
                self._finish(obs)
            else:
                self._start(obs, resume=s.step > 0 or self.link.vehicle.armed)
        elif obs.reached or obs.broken:
            self._finish(obs)
        else:
            dec = self.core.update(obs)
            self._apply(dec)
            self.last_decision = dec
            if over:
                self._finish(obs)
        self._telemetry(obs, self.last_decision.si if self.last_decision else {})
        self.last_step = s.step
        if lockstep:
            self._ack(s.step)
        self.step_times.append(time.perf_counter() - t0)

    def _finish(self, obs: Observation) -> None:
        self.final = obs
        if obs.reached and not obs.broken:
            self.outcome = "delivered"
            self._statustext(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {self.names[self.goal]} t={obs.step}")
        elif obs.broken:
            self.outcome = "broken"
            self._statustext(mav.MAV_SEVERITY_CRITICAL, f"ETGOA broken after {obs.hits} hits t={obs.step}")
        else:
            self.outcome = "not_delivered"
            self._statustext(mav.MAV_SEVERITY_WARNING, f"ETGOA episode over, not delivered t={obs.step}")
        self._event(self.outcome if self.outcome != "not_delivered" else "stopped", obs.step,
                    goal=None if self.goal is None else self.names[self.goal], hits=obs.hits)

    def _on_message(self, m) -> None:
        t = m.get_type()
        if t == "ETGOA_SENSOR":
            if self.core is not None and m.step == self.last_step:
                if m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP:
                    self._ack(m.step)  # a resend: our ack was lost, the vehicle still waits
                return
            if self.core is not None and self.last_step - STALE_STEPS <= m.step < self.last_step:
                return  # a late duplicate of a step already handled
            self.frames.setdefault(m.step, Frame()).sensor = m
        elif t == "ETGOA_DETECTIONS":
            self.frames.setdefault(m.step, Frame()).detections[m.first] = [
                Hazard(KIND_NAME.get(int(m.kind[i]), "crater"), float(m.x[i]), float(m.y[i]), float(m.radius[i]))
                for i in range(min(m.count, 16))]
        elif t == "MISSION_CURRENT":
            self.mission_item = m.seq
            return
        else:
            return
        for step in sorted(self.frames):
            if self.frames[step].complete():
                self._on_frame(self.frames.pop(step))
        newest = max(self.frames, default=0)
        for step in [st for st in self.frames if st < newest - STALE_STEPS]:
            del self.frames[step]  # incomplete leftovers of lost datagrams

    # ------------------------------------------------------------------ health and main loop
    def _check_link(self) -> None:
        healthy = self.link.healthy()
        if self._was_healthy and not healthy:
            self._event("link_lost", self.last_step, since_s=round(time.monotonic() - self.link.vehicle.last_heartbeat, 2))
        elif healthy and not self._was_healthy and self.core is not None:
            self._event("link_restored", self.last_step)
            self._statustext(mav.MAV_SEVERITY_NOTICE, "ETGOA link restored")
            self._resync()
        self._was_healthy = healthy

    def _resync(self) -> None:
        """After a link loss: the vehicle must still drive our goal, in AUTO, armed."""
        if self.outcome or self.goal is None:
            return
        try:
            if self._goal_of_mission(mc.download(self.link)) != self.goal:
                self._send_goal(self.goal)
            self._ensure_driving()
        except LinkError as e:
            log.warning("resync: %s", e)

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
                "goals_chosen": [d["goal"] for d in self.decisions]}

    def close(self) -> None:
        if self.log_file:
            self.log_file.close()
