"""The episode run: each complete frame becomes an Observation and a decision, and its work is carried out.

A frame is, in this order: an episode's first (assess from scratch, resume a vehicle already
on its way, or only report an end the vehicle says happened before we came), its end (REACHED,
BROKEN, EPISODE_OVER), a delivery the vehicle's mission state says we missed, or the next step
the core decides on. No single frame decides an end: a delivery or a break is believed when
consistent with the position, hits and steps seen, or when the vehicle's mission state confirms
it. What the step then asks is a `StepWork` (actions.py).

The run holds the current `Episode` and replaces it whole when the vehicle proves a restart;
what counts across episodes (episodes, restarts) stays here.
"""
from __future__ import annotations

import logging

from companion.core import Decision, new_core
from companion.live import plausibility as pl
from companion.live.actions import call_hook
from companion.live.episode_state import Episode, StepWork
from companion.live.frames import ENDED, Frame
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.observation import Observation

log = logging.getLogger("etgoa.companion")

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...


class EpisodeRun:
    def __init__(self, settings, link, limits, intake, mission, steps, reports, actions, resync, hooks=None):
        self.settings = settings
        self.view = settings.view
        self.names = list(self.view.goal_table.names)
        self.link = link
        self.limits = limits
        self.mission = mission
        self.steps = steps
        self.reports = reports
        self.actions = actions
        self.resync = resync
        self.intake = intake  # frames not believed here are counted with those it refused
        self.hooks = hooks
        self.ep = Episode()
        self.episodes = 0  # episodes started or resumed (a restarted vehicle starts a new one)
        self.vehicle_restarts = 0

    def restart(self, kind, m) -> None:
        """The vehicle proved a restart with frame `m` (intake.py): a new episode, from scratch."""
        log.warning("vehicle restarted (%s: step %d -> %d, clock %s -> %d ms): starting a new episode",
                    kind.value, self.ep.last_step, m.step, self.ep.vehicle_ms, m.time_boot_ms)
        self.vehicle_restarts += 1
        self.ep = Episode(witnessed=True)  # proven by its frames; nothing to resync: it starts from scratch
        self.actions.authority.new_episode()
        self.reports.text(mav.MAV_SEVERITY_NOTICE, "ETGOA vehicle restarted: new episode")

    def on_frame(self, fr: Frame) -> None:
        ep = self.ep
        s = fr.sensor
        call_hook(self.hooks, "frame_started", s.step, fr.arrived)
        ended = bool(s.flags & ENDED)
        over = ended or bool(s.flags & F.ETGOA_SENSOR_FLAGS_EPISODE_OVER)
        lockstep = bool(s.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP)
        if ep.core is None:
            resume = s.step > 0 or self.link.vehicle.armed
            mission_goal, complete = self.mission.read_vehicle(ep) if (over or resume) else (None, False)
            if ended and not complete and not self._believed_end(s, mission_goal):
                return self.intake.reject("implausible", s, "an end the vehicle's position and mission do not confirm")
        elif ended and not self._believed_end(s, ep.goal):
            return self.intake.reject("implausible", s, "an end the position, hits and mission state do not confirm")
        obs = self.steps.observation(fr, ep)  # position estimate, then the sensing source (steps.py)
        w = StepWork(obs, None, lockstep, fr.arrived, previous=ep.goal)
        if ep.core is None:
            is_delivered = complete and mission_goal is not None
            if over or is_delivered:
                # over, or delivered before we came: report it from what the vehicle says, never re-task it
                ep.confirm_goal(mission_goal)
                w.finish = True
                w.recovered = is_delivered and not ended
            else:
                w.dec, w.start = self._start(obs, resume, mission_goal)
                w.previous = ep.goal  # the goal of the mission found on the vehicle (resume), or None
        elif ended:
            w.finish = True
        else:
            missed = not lockstep and not getattr(s, "own", False) and (
                ep.check_due or (s.step > ep.last_step + 1 and s.step != ep.checked_step))
            if missed and ep.delivered_goal is None and not self.resync.check_missed(ep):
                return  # cannot ask the vehicle now: not a frame to decide on
            if ep.delivered_goal is not None:
                ep.confirm_goal(ep.delivered_goal)
                w.finish = w.recovered = True
            else:
                w.dec = ep.core.update(obs)
                w.finish = over
        if w.dec is not None:
            ep.decided(w.dec, self.names)
        ep.handled(s, lockstep)
        self.actions.operator.heed(ep, s.step, over or w.finish)  # before the step acts on the vehicle
        self.actions.act(ep, w)
        call_hook(self.hooks, "frame_done", s.step, bool(w.dec and w.dec.assessment), w.previous != ep.goal)

    def _start(self, obs: Observation, resume: bool, mission_goal: int | None) -> tuple[Decision, dict]:
        """An episode's first frame: assess from scratch (t = 0) or resume a vehicle already on its way
        (`mission_goal`: the goal of the mission read back from it)."""
        ep, st = self.ep, self.settings
        # no CPU accounting of the watching in flight (EtGoaCore.watch_clock): nothing reads it here
        ep.begin(new_core(self.view, st.policies, st.strategy, st.seed, watch_clock=None), mission_goal)
        self.episodes += 1
        dec = ep.core.reset(obs, st.chart, trigger="resume" if resume else "initial",
                            goal=mission_goal)
        self.reports.mission(self.view)
        detail = {"resumed": resume, "mission_goal": None if mission_goal is None else self.names[mission_goal],
                  "strategy": st.strategy, "episode": self.episodes, "vehicle_restarts": self.vehicle_restarts}
        return dec, detail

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
