"""The SITL rover: the delivery world behind an ArduPilot-style MAVLink 2 autopilot.

`Vehicle` is the facade, as MAVSDK's System is: it builds one autopilot over one world,
gives each MAVLink service its part of it, and serves them all from one select loop. Each
piece does one job (docs/mavlink.md is the contract):

    autopilot          modes, arming, home, the guided target, the grid step
    rover              the world stepped toward a target, motion, measured position, events
    navigation         the target rule (goal policy or greedy cell)
    mission_run        flying the stored mission in AUTO
    sensing            the per-step ETGOA bundle and its lockstep acknowledgement
    telemetry_streams  standard telemetry on request and on per-link streams
    dispatch           routing received frames, handing local ones to their service
    outbox             sending to a peer, a link or every link
    mavlink/*          the protocols themselves, without sockets or autopilot state

The world never imports MAVLink.
"""
from __future__ import annotations

import select
import time

from etgoa_msgs.mavlink import etgoa as dialect
from etgoa_msgs.mavlink import signing
from etgoa_msgs.mavlink.links import Link
from etgoa_msgs.mavlink.received import Received
from mission_specs.model.geo import GridFrame
from sitl_sim import vehicle_params
from sitl_sim.autopilot import Autopilot
from sitl_sim.clock import StepClock
from sitl_sim.dispatch import Dispatcher
from sitl_sim.services import timesync
from sitl_sim.services.commands import CommandService
from sitl_sim.services.mission import MissionProtocol, MissionStore
from sitl_sim.services.params import ParamService, ParamTable
from sitl_sim.services.routing import Routes
from sitl_sim.services.setpoints import Setpoints
from sitl_sim.outbox import Outbox
from sitl_sim.rover import Rover
from sitl_sim.sensing import Sensing
from sitl_sim.telemetry_streams import Telemetry
from sitl_sim.world import DeliveryWorld

COMPID = 1  # the autopilot component (MAVSDK discovers autopilots on component 1 only)


class Vehicle:
    def __init__(self, spec, policies, links: list[Link], *, sysid: int = 1, speedup: float = 1.0,
                 lockstep: bool = False, seed: int = 0, signing_key: bytes | None = None, tlog=None,
                 log=None, clock=time.monotonic, obstacles: bool = False):
        self.sysid = sysid
        self.links = links
        self.tlog = tlog
        self.log = log or (lambda text: None)
        self.now = clock
        t0 = clock()
        frame = GridFrame.from_spec(spec)
        self.world = DeliveryWorld(spec, policies)
        self.clock = StepClock(speedup, lockstep)
        # one signing state for all links: a frame captured on one cannot be replayed on another
        self.signing = None if signing_key is None else signing.SigningState(signing_key)
        for i, link in enumerate(links):
            if self.signing is not None:
                signing.enable(link, self.signing, link_id=i)
            if tlog is not None:
                link.on_frame = tlog.on_link(i)
        self.errors = 0  # handler exceptions survived (should stay 0; counted so tests can tell)
        self.params = ParamTable(vehicle_params.definitions(spec, sysid, speedup, lockstep, seed),
                                 lambda name, value: vehicle_params.apply(self.params, name, self.world, self.clock))
        self.outbox = Outbox(links, self.log)
        store = MissionStore()
        # The autopilot announces changes through telemetry and sensing, which read its state:
        # the late-bound lambdas close that loop.
        self.autopilot = Autopilot(spec, Rover(self.world, frame, self.params), store, self.params, self.clock,
                                   self.outbox, announce=lambda msg_id: self.telemetry.announce(msg_id),
                                   publish=lambda now: self.sensing.publish(now), now=clock)
        self.sensing = Sensing(self.autopilot, self.clock, self.outbox, clock, t0, obstacles)
        self.telemetry = Telemetry(self.autopilot, self.sensing, frame, links, self.outbox,
                                   sysid=sysid, now=clock, t0=t0, fault=self._fault)
        run = self.autopilot.mission
        self.mission = MissionProtocol(store, run.home_item, run.on_stored, run.on_set_current)
        commands = CommandService(self.autopilot, run, self.telemetry)
        params = ParamService(self.params, lambda name, why: self.outbox.text(
            dialect.MAV_SEVERITY_WARNING, f"Param {name} not set: {why}"))
        setpoints = Setpoints(self.autopilot, frame)
        handlers = {}
        for handle, types in ((commands.handle, CommandService.MESSAGES),
                              (lambda m, peer: self.mission.handle(m, peer, self.now()), MissionProtocol.MESSAGES),
                              (params.handle, ParamService.MESSAGES), (setpoints.handle, Setpoints.MESSAGES),
                              (self.sensing.on_ack, Sensing.MESSAGES), (timesync.answer, timesync.MESSAGES)):
            handlers.update(dict.fromkeys(types, handle))
        self.dispatch = Dispatcher(Routes(sysid, COMPID), links, handlers, self.outbox,
                                   own=(sysid, COMPID), fault=self._fault)
        self.rejections = None if signing_key is None else signing.Rejections(
            links, lambda total: self.params.set("SIM_SIG_REJECT", total, force=True),
            lambda text: self.outbox.text(dialect.MAV_SEVERITY_WARNING, text))
        self.autopilot.reset(seed)

    def _fault(self, text: str) -> None:
        self.errors += 1
        self.log(text)

    def handle(self, rec: Received, link: Link) -> None:
        self.dispatch.handle(rec, link)

    # ------------------------------------------------------------------ the loop
    def poll(self, now: float) -> float:
        """Do everything due at `now`; return when something is next due."""
        self.telemetry.poll(now)
        self.outbox.send_all(self.mission.poll(now))
        if self.clock.step_due(now, self.autopilot.running):
            self._step(now)
        elif now >= self.clock.next_publish_at():
            self.sensing.publish(now)
        if self.rejections is not None:
            self.rejections.poll(now)
        return min(self.telemetry.next_deadline(), self.mission.next_deadline(),
                   self.clock.next_step_at(self.autopilot.running), self.clock.next_publish_at())

    def _step(self, now: float) -> None:
        try:
            self.autopilot.step(now)
            self.sensing.publish(now)
        except Exception as e:  # a simulator bug: say so and stop the episode rather than the process
            self._fault(f"error in step {self.autopilot.rover.obs.step + 1}: {e!r}")
            if not self.autopilot.episode_over:
                self.autopilot.end_episode(f"internal error: {type(e).__name__}")
            self.sensing.publish(now)

    def serve(self, stop=lambda: False) -> None:
        """Run until stop() is true: receive, handle, poll, sleep until the next deadline."""
        self.outbox.send(self.autopilot.heartbeat())
        self.sensing.publish(self.now())
        while not stop():
            now = self.now()
            deadline = self.poll(now)
            timeout = min(max(deadline - self.now(), 0.0), 0.2)
            if timeout != timeout:  # NaN: a deadline got poisoned; poll again soon rather than die
                timeout = 0.2
            try:
                ready, _, _ = select.select(self.links, [], [], timeout)
            except InterruptedError:
                continue
            for link in ready:
                for rec in link.receive():
                    try:
                        self.handle(rec, link)
                    except Exception as e:  # routing a hostile frame must not end the loop either
                        self._fault(f"error routing {rec.msg.get_type()}: {e!r}")
            if self.tlog is not None:
                self.tlog.flush()

    def summary(self) -> str:
        obs = self.autopilot.rover.obs
        parts = [f"step {obs.step}", f"hits {obs.hits}", f"mode {self.autopilot.mode.name}",
                 f"cancelled uploads {self.mission.cancelled_uploads}", f"handler errors {self.errors}"]
        for l in self.links:
            s = l.stats
            parts.append(f"{l.name}: rx {s.rx_messages} bad {s.rx_bad} unknown {s.rx_unknown} "
                         f"rejected {s.rx_rejected} tx {s.tx_messages}")
        return "; ".join(parts)
