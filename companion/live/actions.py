"""Carrying out what a step asks (a `StepWork`): the vehicle's mission, reports, driving, the end, telemetry, the ack.

Every part is done once and marked so: a link failure mid-way raises LinkError and leaves
the rest in `Episode.work`, finished when the vehicle answers again (router.py for a
republished frame, resync.py after a link loss), never decided or reported twice.

`hooks` (optional) is told when an ack goes out and a mission is confirmed, and, through
`call_hook`, when a frame starts and ends: bench/agent_bench.py times the companion through
it; the product keeps no figures.
"""
from __future__ import annotations

from etgoa_msgs import feed_schema as fs
from companion.live.episode_state import Episode, StepWork
from companion.live.operator import mode_name
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.observation import Observation


def call_hook(hooks, name: str, *args) -> None:
    fn = getattr(hooks, name, None)
    if fn is not None:
        fn(*args)


class Actions:
    def __init__(self, view, link, mission, reports, rejected, operator, hooks=None):
        self.view = view
        self.link = link
        self.mission = mission
        self.reports = reports
        self.names = reports.names
        self.rejected = rejected  # the intake's counts, shown in telemetry
        self.operator = operator  # how far the companion may act, and the operator's hand (operator.py)
        self.authority = operator.authority
        self.hooks = hooks

    def act(self, ep: Episode, w: StepWork) -> None:
        """Carry out what `w` still asks (see StepWork); raises LinkError, leaving the rest for later."""
        ep.working_on(w)
        dec = w.dec
        if self.authority.takeover_due and ep.core is not None:
            self.operator.take_over(ep, self.send_goal)
            w.announced = True  # take_over said where it drives now
        if dec is not None:
            self.steer(ep, dec, w)
            if dec.assessment is not None and not w.reported:
                ep.note_confidence(dec.assessment.chosen_assessment.confidence)
                self.reports.assessment(dec.assessment, dec.changed)
                self.reports.confidence(dec.assessment)  # graphable beside the STATUSTEXT lines
                w.reported = True
        if w.start is not None:
            if self.authority.may_drive():
                self.operator.drive()
            goal = ep.goal if ep.goal is not None else ep.core.goal
            self.reports.event("started", w.obs.step, goal=self.names[goal], **w.start)
            w.start = None
        if w.finish:
            self.finish(ep, w.obs, w.recovered)
            w.finish = False
        if w.lockstep:
            self.ack(w.obs.step)
        # after the ack: the feed is for ground stations, the vehicle's next step need not wait
        # for it (its JSON and zenoh put were most of a plain step's time outside the core)
        self.telemetry(ep, w.obs)
        ep.work_done()

    def steer(self, ep: Episode, dec, w: StepWork) -> None:
        """The decided goal: made the vehicle's mission when the authority allows it, else proposed
        to the operator (propose) or reported as advice (advise); a stand-down only reports it."""
        auth = self.authority
        if dec.goal != ep.goal:
            if auth.may_send(dec.goal):
                if not self.operator.still_ours(ep, dec.step):
                    return  # the operator's mission stays; we assess and report only from here
                self.send_goal(ep, dec.goal, w)
                ep.confirm_goal(dec.goal)
                auth.sent(dec.goal)
                if not auth.may_drive():
                    self.operator.drive()  # an accepted proposal: driven as command mode drives it
            elif auth.wants_proposal(dec.goal):
                self.propose(ep, dec)
        if auth.wants_advice(dec.goal):
            auth.advise(dec.goal)
            name, why = self.names[dec.goal], self._why(dec)
            self.reports.text(mav.MAV_SEVERITY_NOTICE, f"ETGOA advises {name}{why}")
            self.reports.event("advice", dec.step, goal=name, current=self._name(ep.goal))
        if not w.announced and dec.goal == ep.goal:
            if w.previous is not None and dec.goal != w.previous:
                self.reports.text(mav.MAV_SEVERITY_NOTICE,
                                  f"ETGOA goal {self.names[w.previous]} -> {self.names[dec.goal]}{self._why(dec)}")
                self.reports.event("goal_changed", dec.step,
                                   **{"from": self.names[w.previous], "to": self.names[dec.goal]})
            w.announced = True

    def propose(self, ep: Episode, dec) -> None:
        self.authority.propose(dec.goal)
        name, number = self.names[dec.goal], dec.goal + 1
        self.reports.text(mav.MAV_SEVERITY_NOTICE, f"ETGOA proposes {name}{self._why(dec)}: USER_1 p1={number}")
        self.reports.event("proposal", dec.step, goal=name, current=self._name(ep.goal),
                           accept=f"MAV_CMD_USER_1 param1={number}")

    def _name(self, goal: int | None) -> str | None:
        return None if goal is None else self.names[goal]

    def _why(self, dec) -> str:
        """ conf 0.81 (A3 0.35): the chosen goal's confidence and the runner-up's, when assessed now."""
        if dec.assessment is None:
            return ""
        goals = sorted(dec.assessment.goals, key=lambda g: -g.confidence)
        chosen = next(g for g in goals if g.goal == dec.goal)
        other = next((g for g in goals if g.goal != dec.goal), None)
        tail = f" ({self.names[other.goal]} {other.confidence:.2f})" if other is not None else ""
        return f" conf {chosen.confidence:.2f}{tail}"

    def send_goal(self, ep: Episode, goal: int, w: StepWork | None = None) -> None:
        self.mission.send_goal(ep, goal)
        if w is not None:
            call_hook(self.hooks, "mission_confirmed", w.obs.step, w.arrived)

    def ack(self, step: int) -> None:
        sysid, comp = self.link.target
        call_hook(self.hooks, "ack", step)
        self.link.send(mav.MAVLink_etgoa_step_ack_message(sysid, comp, step))

    def finish(self, ep: Episode, obs: Observation, recovered: bool = False) -> None:
        """The episode's end, reported once. `recovered`: delivered by the vehicle's mission state,
        in a frame we did not see, so `obs` is a later one and the text says `by t=`."""
        name = None if ep.goal is None else self.names[ep.goal]
        detail = {"goal": name, "hits": obs.hits}
        outcome = ep.end(obs, recovered, self.view.episode.delivery_budget)
        if recovered:
            detail["recovered"] = True
            self.reports.text(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {name or '?'} by t={obs.step}")
        elif outcome == "delivered":
            self.reports.text(mav.MAV_SEVERITY_INFO, f"ETGOA delivered at {name or '?'} t={obs.step}")
        elif outcome == "broken":
            self.reports.text(mav.MAV_SEVERITY_CRITICAL, f"ETGOA broken after {obs.hits} hits t={obs.step}")
        else:
            self.reports.text(mav.MAV_SEVERITY_WARNING, f"ETGOA episode over, not delivered t={obs.step}")
        self.reports.event(outcome if outcome != "not_delivered" else "stopped", obs.step, **detail)

    def telemetry(self, ep: Episode, obs: Observation) -> None:
        lat, lon = self.mission.grid.cell_to_latlon(obs.x, obs.y)
        self.reports.telemetry({
            "step": obs.step, "x": obs.x, "y": obs.y, "lat": lat, "lon": lon, "craters": obs.craters, "dust": obs.dust,
            "hits": obs.hits, "si": ep.last_decision.si if ep.last_decision else {},
            "evidence": ep.core.trigger.levels() if ep.core is not None else {},
            "mode": mode_name(self.link.vehicle.custom_mode), "armed": bool(self.link.vehicle.armed),
            "mission_item": ep.mission_item, "goal": None if ep.goal is None else self.names[ep.goal], "confidence": ep.last_confidence,
            "rejected": {"malformed": self.rejected["malformed"], "implausible": self.rejected["implausible"]},
            "seen": fs.hazard_list(obs.detections)})
        if ep.core is not None:
            self.reports.belief(obs.step, ep.core.belief.hazards)
