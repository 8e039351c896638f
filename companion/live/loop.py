"""The companion's loop: vehicle telemetry in, ET-GOA decisions out, reports to everyone.

`Companion` wires the parts and runs the loop: each message goes to its handler (router.py);
each complete frame is checked, decided on and acted on by the episode run (episode_run.py,
actions.py); link losses and missed frames are caught up with (resync.py). In lockstep the
step is acknowledged (ETGOA_STEP_ACK) only after all of that, so the vehicle's next step sees
exactly what an in-process run would. The companion knows only what the vehicle reports plus
the AgentView.

`hooks` (optional) is told when a frame starts and ends, an ack goes out and a mission is
confirmed: bench/agent_bench.py times the companion through it; the product keeps no figures.
"""
from __future__ import annotations

import gc
import logging
import time

from companion.live import plausibility as pl
from companion.live.actions import Actions
from companion.live.authority import Authority
from companion.live.episode_run import EpisodeRun
from companion.live.intake import Intake
from companion.live.mission import MissionSide
from companion.live.operator import Operator
from companion.live.reports import Reports
from companion.live.resync import Resync
from companion.live.router import Router
from companion.live.settings import CompanionSettings
from companion.live.steps import StepSource
from companion.streams import NEEDED, StreamRequests
from companion.vehicle_link import AUTOPILOT_COMPID, LinkError, VehicleLink
from etgoa_msgs.mavlink import etgoa as mav

log = logging.getLogger("etgoa.companion")

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...
DECODE_ERRORS = (ValueError, TypeError, IndexError, KeyError, OverflowError)


def settle_heap() -> None:
    """Collect, then freeze what is left (modules, the spec, its tables: ~110,000 objects that live
    as long as the process) out of the cyclic collector's reach. Unfrozen, each full collection
    walked them all, mid-step: 25-45 ms, once in 20 demo episodes (1,161 steps) in-process; frozen,
    none ran in the same episodes. Garbage is collected first: frozen garbage would never be."""
    gc.collect()
    gc.freeze()


class Companion:
    def __init__(self, settings: CompanionSettings, link: VehicleLink, *, feed=None, sensing=None, hooks=None):
        """`feed`, `sensing` and `hooks` have lives of their own; the companion closes `sensing`
        (default: hazards from the vehicle's ETGOA frames)."""
        from companion.sensing.dialect import DialectSensing

        self.settings = settings
        self.link = link
        view = settings.view
        self.names = list(view.goal_table.names)
        self.limits = pl.Limits.of(view)
        self.mission = MissionSide(link, view, settings.goal_by)
        self.sensing = sensing or DialectSensing()  # where hazards come from (companion.sensing)
        self.steps = StepSource(view, self.mission.grid, self.sensing, settings.step_timeout, link.clock)
        self.reports = Reports(link.send, settings.vehicle_id, self.names, feed, settings.log_path,
                               confidence_hz=settings.confidence_hz)
        self.intake = Intake(self.limits, link)
        self.authority = Authority(settings.authority, settings.may_arm)
        self.operator = Operator(self.authority, link, self.mission, self.reports, self.names)
        self.actions = Actions(view, link, self.mission, self.reports, self.intake.rejected, self.operator, hooks)
        self.resync = Resync(link, self.mission, self.actions, self.reports, self.operator)
        self.episode_run = EpisodeRun(settings, link, self.limits, self.intake, self.mission, self.steps, self.reports,
                               self.actions, self.resync, hooks)
        self.streams = StreamRequests(link, {**NEEDED, **self.sensing.streams}) if settings.request_streams else None
        self.router = Router(self.episode_run, self.intake, self.steps, self.mission, self.actions, self.resync,
                             self.limits, link, self.operator, self.streams)

    # the episode's figures, as callers read them
    ep = property(lambda self: self.episode_run.ep)  # the current episode (replaced when the vehicle restarts)
    outcome = property(lambda self: self.ep.outcome)
    goal = property(lambda self: self.ep.goal)
    last_step = property(lambda self: self.ep.last_step)
    core = property(lambda self: self.ep.core)
    decisions = property(lambda self: self.ep.decisions)
    episodes = property(lambda self: self.episode_run.episodes)
    vehicle_restarts = property(lambda self: self.episode_run.vehicle_restarts)
    rejected = property(lambda self: self.intake.rejected)  # frames and messages not believed, by kind
    malformed = property(lambda self: self.rejected["malformed"])
    implausible = property(lambda self: self.rejected["implausible"])

    def _handle(self, rec) -> None:
        try:
            self.router.on_message(rec)
        except LinkError as e:
            log.warning("%s", e)  # the vehicle went silent mid-transaction; link health takes over
        except DECODE_ERRORS as e:
            # a message that decoded but makes no sense: count it and go on, never crash
            self.intake.reject("malformed", rec.msg, f"{type(e).__name__}: {e}")

    def run(self, timeout_s: float = 30.0, linger_s: float = 0.5, stop=None) -> str:
        """Run until the episode is over (or `stop()`); returns the outcome."""
        settle_heap()
        self.link.wait_autopilot(timeout_s)
        self.resync.was_healthy = True
        if self.streams is not None:
            self.streams.start(self.link.clock())
        while self.ep.outcome is None and not (stop and stop()):
            rec = self.link.next_message(0.05)
            self.resync.check_link(self.ep)
            self.reports.tick()  # the confidence at its steady rate, between assessments too
            if self.streams is not None:
                self.streams.check(self.link.clock())
            self.mission.readback.poll(self.link.clock())  # its resends; the answers come as messages
            if rec is not None:
                self._handle(rec)
        end = time.monotonic() + linger_s
        while time.monotonic() < end:  # let the last acks, texts and feed messages out
            rec = self.link.next_message(0.02)
            m = rec.msg if rec is not None else None
            if m is not None and m.get_type() == "ETGOA_SENSOR" and m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP \
                    and m.get_srcComponent() == AUTOPILOT_COMPID:
                self.actions.ack(m.step)
        return self.ep.outcome or "stopped"

    def summary(self) -> dict:
        """The episode as `EpisodeResult.summary()` reports it in-process (for equivalence checks)."""
        st = self.settings
        return self.ep.summary(st.seed, st.strategy, self.names, self.episodes, self.vehicle_restarts,
                               dict(self.rejected))

    def close(self) -> None:
        self.reports.close()
        self.sensing.close()
