"""The companion's loop: vehicle telemetry in, ET-GOA decisions out, reports to everyone.

Per step the vehicle sends ETGOA_SENSOR and its ETGOA_DETECTIONS (docs/mavlink.md). A frame
is first checked (plausibility.py: ranges, then consistency with the episode), classified
(frames.classify), and once complete the companion estimates its position, builds the
Observation (the sensing source's reading: steps.py) and lets the core decide; a vehicle that
sends no ETGOA frames gets the companion's own steps from its position reports (own_steps.py).
What the step then asks (mission, reports, arming, ack) is a `StepWork` finished after a link
failure, not redone. In lockstep the step is acknowledged
(ETGOA_STEP_ACK) only after all of that, so the vehicle's next step sees exactly what an
in-process run would. The companion knows only what the vehicle reports plus the AgentView.

No single frame decides: a delivery or a break is believed when consistent with the position,
hits and steps seen, or when the vehicle's mission state confirms it; a restart needs the
vehicle's own evidence (RestartWitness). Wherever frames may have been missed (real time) the
companion asks the vehicle's mission state (MISSION_CURRENT) before acting.

`hooks` (optional) is told when a frame starts and ends, an ack goes out and a mission is
confirmed: bench/agent_bench.py times the companion through it; the product keeps no figures.
"""
from __future__ import annotations

import logging
import time

from etgoa_msgs import feed_schema as fs
from companion.core import Decision, new_core
from companion.live import plausibility as pl
from companion.live.episode_state import Episode, StepWork
from companion.live.frames import Frame, FrameKind, hazard
from companion.live.intake import Intake
from companion.live.mission import MissionSide
from companion.live.reports import Reports
from companion.live.settings import CompanionSettings
from companion.live.steps import POSITION_TYPES, StepSource
from companion.vehicle_link import AUTOPILOT_COMPID, LinkError, VehicleLink
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.modes import RoverMode
from mission_specs.model.goals import delivered
from mission_specs.model.observation import Observation

log = logging.getLogger("etgoa.companion")

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...
ENDED = F.ETGOA_SENSOR_FLAGS_REACHED | F.ETGOA_SENSOR_FLAGS_BROKEN  # frames that carry their outcome
OVER = ENDED | F.ETGOA_SENSOR_FLAGS_EPISODE_OVER  # frames after which the vehicle drives no more
DECODE_ERRORS = (ValueError, TypeError, IndexError, KeyError, OverflowError)


def _mode_name(custom_mode) -> str:
    try:
        return RoverMode(custom_mode).name
    except ValueError:
        return str(custom_mode)


class Companion:
    def __init__(self, settings: CompanionSettings, link: VehicleLink, *, feed=None, sensing=None, hooks=None):
        """`feed`, `sensing` and `hooks` have lives of their own; the companion closes `sensing`
        (default: hazards from the vehicle's ETGOA frames)."""
        from companion.sensing.dialect import DialectSensing

        self.settings = settings
        view = self.view = settings.view
        self.link = link
        self.seed, self.policies, self.strategy = settings.seed, settings.policies, settings.strategy
        self.names = list(view.goal_table.names)
        self.limits = pl.Limits.of(view)
        self.mission = MissionSide(link, view, settings.goal_by)
        self.sensing = sensing or DialectSensing()  # where hazards come from (companion.sensing)
        self.steps = StepSource(view, self.mission.grid, self.sensing, settings.step_timeout, link.clock)
        self.reports = Reports(link.send, settings.vehicle_id, self.names, feed, settings.log_path)
        self.hooks = hooks
        self.ep = Episode()
        self.intake = Intake(self.limits, link)
        self.episodes = 0  # episodes started or resumed (a restarted vehicle starts a new one)
        self.vehicle_restarts = 0
        self._was_healthy = False

    # the episode's figures, as callers read them
    outcome = property(lambda self: self.ep.outcome)
    goal = property(lambda self: self.ep.goal)
    last_step = property(lambda self: self.ep.last_step)
    core = property(lambda self: self.ep.core)
    decisions = property(lambda self: self.ep.decisions)
    rejected = property(lambda self: self.intake.rejected)  # frames and messages not believed, by kind
    malformed = property(lambda self: self.rejected["malformed"])
    implausible = property(lambda self: self.rejected["implausible"])

    def _hook(self, name: str, *args) -> None:
        fn = getattr(self.hooks, name, None)
        if fn is not None:
            fn(*args)

    def _reject(self, what: str, m, why: str) -> None:
        self.intake.reject(what, m, why)

    # ------------------------------------------------------------------ acting
    def _telemetry(self, obs: Observation) -> None:
        ep = self.ep
        lat, lon = self.mission.grid.cell_to_latlon(obs.x, obs.y)
        self.reports.telemetry({
            "step": obs.step, "x": obs.x, "y": obs.y, "lat": lat, "lon": lon, "craters": obs.craters, "dust": obs.dust,
            "hits": obs.hits, "si": ep.last_decision.si if ep.last_decision else {},
            "evidence": ep.core.trigger.levels() if ep.core is not None else {},
            "mode": _mode_name(self.link.vehicle.custom_mode), "mission_item": ep.mission_item,
            "goal": None if ep.goal is None else self.names[ep.goal], "confidence": ep.last_confidence,
            "rejected": {"malformed": self.malformed, "implausible": self.implausible},
            "seen": fs.hazard_list(obs.detections)})
        if ep.core is not None:
            self.reports.belief(obs.step, ep.core.belief.hazards)

    def _send_goal(self, goal: int, w: StepWork | None = None) -> None:
        self.mission.send_goal(self.ep, goal)
        if w is not None:
            self._hook("mission_confirmed", w.obs.step, w.arrived)

    def _act(self, w: StepWork) -> None:
        """Carry out what `w` still asks (see StepWork); raises LinkError, leaving the rest for later."""
        ep = self.ep
        ep.work = w
        dec = w.dec
        if dec is not None:
            if dec.goal != ep.goal:
                self._send_goal(dec.goal, w)
                ep.goal = dec.goal
            if not w.announced:
                if w.previous is not None and dec.goal != w.previous:
                    self.reports.event("goal_changed", dec.step,
                                       **{"from": self.names[w.previous], "to": self.names[dec.goal]})
                w.announced = True
            if dec.assessment is not None and not w.reported:
                ep.last_confidence = dec.assessment.chosen_assessment.confidence
                self.reports.assessment(dec.assessment, dec.changed)
                self.reports.confidence(dec.assessment)  # graphable beside the STATUSTEXT lines
                w.reported = True
        if w.start is not None:
            self.mission.ensure_driving()
            self.reports.event("started", w.obs.step, goal=self.names[ep.goal], **w.start)
            w.start = None
        if w.finish:
            self._finish(w.obs, w.recovered)
            w.finish = False
        self._telemetry(w.obs)
        if w.lockstep:
            self._ack(w.obs.step)
        ep.work = None

    def _ack(self, step: int) -> None:
        sysid, comp = self.link.target
        self._hook("ack", step)
        self.link.send(mav.MAVLink_etgoa_step_ack_message(sysid, comp, step))

    def _finish(self, obs: Observation, recovered: bool = False) -> None:
        """The episode's end, reported once. `recovered`: delivered by the vehicle's mission state,
        in a frame we did not see, so `obs` is a later one and the text says `by t=`."""
        ep = self.ep
        ep.final = obs
        name = None if ep.goal is None else self.names[ep.goal]
        detail = {"goal": name, "hits": obs.hits}
        if recovered:
            ep.outcome = "delivered"
            detail["recovered"] = True
            self.reports.text(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {name or '?'} by t={obs.step}")
        elif delivered(obs.reached, obs.broken, obs.step, self.view.episode.delivery_budget):
            ep.outcome = "delivered"
            self.reports.text(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {name or '?'} t={obs.step}")
        elif obs.broken:
            ep.outcome = "broken"
            self.reports.text(mav.MAV_SEVERITY_CRITICAL, f"ETGOA broken after {obs.hits} hits t={obs.step}")
        else:
            ep.outcome = "not_delivered"
            self.reports.text(mav.MAV_SEVERITY_WARNING, f"ETGOA episode over, not delivered t={obs.step}")
        self.reports.event(ep.outcome if ep.outcome != "not_delivered" else "stopped", obs.step, **detail)

    # ------------------------------------------------------------------ per step
    def _start(self, obs: Observation, resume: bool, mission_goal: int | None) -> tuple[Decision, dict]:
        """An episode's first frame: assess from scratch (t = 0) or resume a vehicle already on its way
        (`mission_goal`: the goal of the mission read back from it)."""
        ep = self.ep
        ep.core = new_core(self.view, self.policies, self.strategy, self.seed)
        self.episodes += 1
        ep.goal = mission_goal
        dec = ep.core.reset(obs, self.view.known_map(self.seed), trigger="resume" if resume else "initial",
                            goal=mission_goal)
        self.reports.mission(self.view)
        detail = {"resumed": resume, "mission_goal": None if mission_goal is None else self.names[mission_goal],
                  "strategy": self.strategy, "episode": self.episodes, "vehicle_restarts": self.vehicle_restarts}
        return dec, detail

    def _check_missed(self) -> bool:
        """Frames were missed (real time): before the core acts again, ask whether the vehicle
        delivered meanwhile (sets `delivered_goal`). False when it cannot be asked now (the link is
        down): the frame in hand is then left unhandled, and the next one asks again."""
        ep = self.ep
        ep.check_due = True
        if not self.link.healthy():
            return False
        try:
            ep.delivered_goal = self.mission.delivered_meanwhile(ep)
        except LinkError as e:
            log.warning("mission state after missed frames: %s", e)
            return False
        ep.check_due = False
        return True

    def _believed_end(self, s, mission_goal: int | None) -> bool:
        """May this frame's REACHED / BROKEN end the episode? From the frame and history, or, for a
        delivery that does not add up, the vehicle's mission state asked now (raises LinkError)."""
        h = self.ep.history
        if s.flags & F.ETGOA_SENSOR_FLAGS_BROKEN:
            return pl.break_plausible(s, h, self.limits, self.link.vehicle.critical)
        # at an episode's start a forged pair of frames can claim any position, so only the
        # vehicle's mission state vouches there; later the position must follow the history too
        if h.last_step >= 0 and pl.reach_plausible(s, mission_goal, self.view, self.limits):
            return True
        return self.mission.complete(self.ep)  # the vehicle vouches for it, or not

    def _on_frame(self, fr: Frame) -> None:
        ep = self.ep
        s = fr.sensor
        self._hook("frame_started", s.step)
        ended = bool(s.flags & ENDED)
        over = ended or bool(s.flags & F.ETGOA_SENSOR_FLAGS_EPISODE_OVER)
        lockstep = bool(s.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP)
        if ep.core is None:
            resume = s.step > 0 or self.link.vehicle.armed
            mission_goal, complete = self.mission.read_vehicle(ep) if (over or resume) else (None, False)
            if ended and not complete and not self._believed_end(s, mission_goal):
                return self._reject("implausible", s, "an end the vehicle's position and mission do not confirm")
        elif ended and not self._believed_end(s, ep.goal):
            return self._reject("implausible", s, "an end the position, hits and mission state do not confirm")
        obs = self.steps.observation(fr, ep)  # position estimate, then the sensing source (steps.py)
        w = StepWork(obs, None, lockstep, fr.arrived, previous=ep.goal)
        if ep.core is None:
            is_delivered = complete and mission_goal is not None
            if over or is_delivered:
                # over, or delivered before we came: report it from what the vehicle says, never re-task it
                ep.goal = mission_goal
                w.finish = True
                w.recovered = is_delivered and not ended
            else:
                w.dec, w.start = self._start(obs, resume, mission_goal)
                w.previous = ep.goal  # the goal of the mission found on the vehicle (resume), or None
        elif ended:
            w.finish = True
        else:
            missed = not lockstep and not getattr(s, "own", False) and (ep.check_due or (s.step > ep.last_step + 1 and s.step != ep.checked_step))
            if missed and ep.delivered_goal is None and not self._check_missed():
                return  # cannot ask the vehicle now: not a frame to decide on
            if ep.delivered_goal is not None:
                ep.goal = ep.delivered_goal
                w.finish = w.recovered = True
            else:
                w.dec = ep.core.update(obs)
                w.finish = over
        if w.dec is not None:
            ep.last_decision = w.dec
            ep.goals_per_step.append(w.dec.goal)
            if w.dec.assessment is not None:
                ep.decisions.append({"step": w.dec.step, "goal": self.names[w.dec.goal], "trigger": w.dec.trigger})
        ep.last_step = s.step
        ep.history = pl.History(s.step, s.x, s.y, s.hits, lockstep)
        self._act(w)
        self._hook("frame_done", s.step, bool(w.dec and w.dec.assessment), w.previous != ep.goal)

    # ------------------------------------------------------------------ messages
    def _on_sensor(self, m) -> bool:
        """An ETGOA_SENSOR; True when it may have completed a frame."""
        kind, restarted = self.intake.admit(self.ep, m)
        if kind is None:
            return False
        if restarted:
            log.warning("vehicle restarted (%s: step %d -> %d, clock %s -> %d ms): starting a new episode",
                        kind.value, self.ep.last_step, m.step, self.ep.vehicle_ms, m.time_boot_ms)
            self.vehicle_restarts += 1
            self.ep = Episode(witnessed=True)  # proven by its frames; nothing to resync: it starts from scratch
            self.reports.text(mav.MAV_SEVERITY_NOTICE, "ETGOA vehicle restarted: new episode")
        ep = self.ep
        ep.vehicle_ms = m.time_boot_ms if ep.vehicle_ms is None else max(ep.vehicle_ms, m.time_boot_ms)
        if ep.resync_due:
            self._resync(m)
        if kind == FrameKind.REPUBLISH:
            if ep.delivered_goal is not None:
                self._on_frame(Frame(sensor=m))  # delivered meanwhile, says the vehicle: end with this frame
            elif ep.work is not None:
                self._act(ep.work)  # finish what a link failure interrupted (it acks at the end)
            elif m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP:
                self._ack(m.step)  # our ack was lost: the vehicle still waits
            return False
        ep.frames.sensor(m, self.steps.frame_detections)
        return True

    def _on_message(self, m) -> None:
        ep = self.ep
        t = m.get_type()
        if t == "ETGOA_SENSOR":
            self.steps.dialect_seen = True
            if not self._on_sensor(m):
                return
        elif t in POSITION_TYPES:
            if m.get_srcComponent() != AUTOPILOT_COMPID:
                return
            own = self.steps.own_frame(m, ep.goal, self.link.vehicle.armed, self.link.target[0])
            if own is None or not self._on_sensor(own):
                return
        elif t == "HEARTBEAT":
            if m.get_srcComponent() == AUTOPILOT_COMPID:
                self.mission.note_autopilot(m.autopilot)  # how its modes are spelled (mission.py)
            return
        elif t == "ETGOA_DETECTIONS":
            if not self.steps.frame_detections:
                return  # the hazards come from another source
            if ep.last_step >= 0 and m.step <= ep.last_step:
                return  # detections of a step already handled (a republished frame)
            if not 0 <= m.step <= self.limits.max_step:
                return self._reject("malformed", m, f"step {m.step} outside the episode")
            ep.frames.detections(m.step, m.first, [hazard(m.kind[i], m.x[i], m.y[i], m.radius[i],
                                                          self.limits.max_radius) for i in range(min(m.count, 16))])
        elif t == "MISSION_CURRENT":
            if m.get_srcComponent() == AUTOPILOT_COMPID:
                ep.mission_item, ep.mission_state = m.seq, getattr(m, "mission_state", 0)
            return
        elif t == "MISSION_ITEM_REACHED":
            if m.seq == 1 and m.get_srcComponent() == self.link.target[1]:
                ep.goal_item_reached = True  # our missions are [home, goal]: item 1 is the goal
            return
        else:
            return
        for fr in ep.frames.complete():
            fr.arrived = getattr(m, "_etgoa_rx", 0.0)
            self._on_frame(fr)
            if self.ep.outcome:
                return
        ep.frames.prune()

    # ------------------------------------------------------------------ health and main loop
    def _check_link(self) -> None:
        healthy = self.link.healthy()
        ep = self.ep
        if self._was_healthy and not healthy:
            # link events are not tied to a step (docs/feed.md): the last step handled goes in the detail
            self.reports.event("link_lost", None, last_step=ep.last_step, since_s=round(self.link.silent_for(), 2))
        elif healthy and not self._was_healthy and ep.core is not None:
            self.reports.event("link_restored", None, last_step=ep.last_step)
            self.reports.text(mav.MAV_SEVERITY_NOTICE, "ETGOA link restored")
            # Resync with the vehicle's next frame, which tells whether it is the same episode
            # (resync: our mission, AUTO, armed) or a restarted vehicle (a new episode).
            ep.resync_due = True
        self._was_healthy = healthy

    def _resync(self, m) -> None:
        """After a link loss: the vehicle must drive our goal, in AUTO, armed; then finish the step in hand.

        `m` is the vehicle's first frame since. In real time the vehicle may have finished while we
        were cut off (its frame says over, or its mission is complete): then nothing is driven and
        the frame, or the mission state, ends the episode. Lockstep waits for us: resync as ever.
        """
        ep = self.ep
        ep.resync_due = False
        if ep.outcome or ep.core is None:
            return
        realtime = not m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP
        try:
            if realtime:
                if not m.flags & ENDED:
                    ep.delivered_goal = self.mission.delivered_meanwhile(ep)
                    ep.check_due, ep.checked_step = False, m.step
                if m.flags & OVER or ep.delivered_goal is not None:
                    if ep.work is not None:  # the vehicle has finished: what the step still asked is void
                        log.warning("step %d: the vehicle has finished; its pending actions are dropped",
                                    ep.work.obs.step)
                        ep.work = None
                    return
            target = ep.core.goal  # the latest decision (confirmed or not)
            if self.mission.vehicle_goal() != target:
                self._send_goal(target)
            ep.goal = target
            self.mission.ensure_driving()
            if ep.work is not None:
                self._act(ep.work)
        except LinkError as e:
            log.warning("resync: %s", e)
            ep.resync_due = True  # again with the next frame
            ep.check_due = ep.check_due or realtime

    def _handle(self, m) -> None:
        try:
            self._on_message(m)
        except LinkError as e:
            log.warning("%s", e)  # the vehicle went silent mid-transaction; link health takes over
        except DECODE_ERRORS as e:
            # a message that decoded but makes no sense: count it and go on, never crash
            self._reject("malformed", m, f"{type(e).__name__}: {e}")

    def run(self, timeout_s: float = 30.0, linger_s: float = 0.5, stop=None) -> str:
        """Run until the episode is over (or `stop()`); returns the outcome."""
        self.link.wait_autopilot(timeout_s)
        self._was_healthy = True
        while self.ep.outcome is None and not (stop and stop()):
            m = self.link.next_message(0.05)
            self._check_link()
            if m is not None:
                self._handle(m)
        end = time.monotonic() + linger_s
        while time.monotonic() < end:  # let the last acks, texts and feed messages out
            m = self.link.next_message(0.02)
            if m is not None and m.get_type() == "ETGOA_SENSOR" and m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP \
                    and m.get_srcComponent() == AUTOPILOT_COMPID:
                self._ack(m.step)
        return self.ep.outcome or "stopped"

    def summary(self) -> dict:
        """The episode as `EpisodeResult.summary()` reports it in-process (for equivalence checks)."""
        return self.ep.summary(self.seed, self.strategy, self.names, self.episodes, self.vehicle_restarts,
                               dict(self.rejected))

    def close(self) -> None:
        self.reports.close()
        self.sensing.close()
