"""The rover's autopilot: what each mode drives to, one grid step at a time.

One grid step per tick of the StepClock, and only while armed and the episode runs:

    target = navigation target of the mode (AUTO: current mission item, GUIDED: the
             reposition target, RTL: home, HOLD/MANUAL: none = hold)
    events = rover.step(target)
    -> events as STATUSTEXT, a reach handled as the mode says (mission progress, GUIDED
       holds, RTL switches to HOLD), the end of the episode

The episode ends after `episode.steps` steps or when the vehicle breaks; the vehicle then
holds, says so, and keeps answering. Every change a client can ask for is a method here
returning a MAV_RESULT, so the MAVLink services only translate messages into calls.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect
from etgoa_msgs.mavlink.modes import RoverMode, heartbeat
from sitl_sim.mission_run import MissionRun
from sitl_sim.navigation import Navigator

S = dialect  # severities and results: S.MAV_SEVERITY_INFO


class Autopilot:
    def __init__(self, spec, rover, store, params, clock, outbox, *, announce, publish, now):
        self.start_cell = tuple(spec.world.start)
        self.rover = rover
        self.nav = Navigator(spec, rover.world, rover.frame)
        self.params = params
        self.clock = clock
        self.outbox = outbox
        self.announce = announce  # msg id -> sent to every link, built from the vehicle's state
        self.publish = publish  # now -> the sensing bundle to every link
        self.now = now
        self.mission = MissionRun(self, store, self.nav, outbox, announce)

    def reset(self, seed: int) -> None:
        """The state of a new episode: disarmed, HOLD, at the start, the mission kept from item 1."""
        self.rover.reset(seed)
        self.mode = RoverMode.HOLD
        self.armed = False
        self.episode_over = ""  # reason, once over
        self.home_cell = self.start_cell
        self.guided_target: tuple[int, int] | None = None
        self.mission.rewind()
        self.params.set("SIM_STEP", 0, force=True)
        self.params.set("ETGOA_SEED", seed, force=True)  # the companion checks it (etgoa_msgs.mavlink.world_id)
        self.clock.reset(0)

    @property
    def running(self) -> bool:
        return self.armed and not self.episode_over

    def heartbeat(self):
        status = (S.MAV_STATE_CRITICAL if self.rover.obs.broken else
                  S.MAV_STATE_ACTIVE if self.armed else S.MAV_STATE_STANDBY)
        return heartbeat(self.mode, self.armed, status)

    def _heartbeat_now(self) -> None:
        self.outbox.send(self.heartbeat())  # clients learn a mode or arming change without waiting a second

    # -- navigation
    def at(self, target) -> bool:
        return self.nav.within_reach(target, self.rover.obs.x, self.rover.obs.y)

    def nav_target(self):
        """(world target or None, label) for the current mode."""
        if self.mode == RoverMode.AUTO:
            return self.mission.target()
        if self.mode == RoverMode.GUIDED and self.guided_target is not None:
            return self.nav.resolve(self.guided_target), "destination"
        if self.mode == RoverMode.RTL:
            return self.nav.resolve(self.home_cell), "home"
        return None, ""

    def on_reached(self, target, label: str) -> None:
        self.outbox.text(S.MAV_SEVERITY_INFO, self.nav.reached_text(target, label))
        if self.mode == RoverMode.AUTO:
            self.mission.item_reached()
        elif self.mode == RoverMode.GUIDED:
            self.guided_target = None  # arrived: hold here, still in GUIDED
        elif self.mode == RoverMode.RTL:
            self.set_mode(RoverMode.HOLD)

    # -- the step
    def step(self, now: float) -> None:
        target, label = self.nav_target()
        events = self.rover.step(target, now)
        obs = self.rover.obs
        self.params.set("SIM_STEP", obs.step, force=True)
        self.clock.on_step(now, obs.step)
        for severity, text in events:
            self.outbox.text(severity, text)
        if target is not None and obs.reached and not obs.broken:
            self.on_reached(target, label)
        if obs.broken:
            self.end_episode("vehicle broken")
        elif obs.step >= self.rover.world.spec.episode.steps:
            self.end_episode("last step")

    def end_episode(self, reason: str) -> None:
        self.episode_over = reason
        self.set_mode(RoverMode.HOLD)
        self.outbox.text(S.MAV_SEVERITY_NOTICE, f"Episode over at step {self.rover.obs.step} ({reason}); holding")

    # -- what clients ask for
    def set_mode(self, mode: RoverMode) -> int:
        if mode == RoverMode.AUTO:
            if not self.mission.store.has_mission:
                self.outbox.text(S.MAV_SEVERITY_WARNING, "Mode change to AUTO failed: no mission")
                return S.MAV_RESULT_FAILED
            was_auto = self.mode == RoverMode.AUTO
            self.mode = mode
            self.mission.enter_auto(was_auto)
        else:
            self.mode = mode
        if mode != RoverMode.GUIDED:
            self.guided_target = None
        self._heartbeat_now()
        return S.MAV_RESULT_ACCEPTED

    def arm(self, armed: bool, force: bool) -> int:
        if armed == self.armed:
            return S.MAV_RESULT_ACCEPTED
        if armed and self.episode_over:
            self.outbox.text(S.MAV_SEVERITY_WARNING, f"Arm: episode over ({self.episode_over}); reboot for a new one")
            return S.MAV_RESULT_DENIED
        self.armed = armed
        if armed:
            self.clock.start(self.now())
        self.outbox.text(S.MAV_SEVERITY_INFO, "Armed" if armed else "Disarmed")
        self._heartbeat_now()
        return S.MAV_RESULT_ACCEPTED

    def reposition(self, lat_e7: int, lon_e7: int, change_mode: bool) -> int:
        if self.mode != RoverMode.GUIDED:
            if not change_mode:
                self.outbox.text(S.MAV_SEVERITY_WARNING, "Reposition refused: not in GUIDED")
                return S.MAV_RESULT_DENIED
            self.set_mode(RoverMode.GUIDED)
        self.guide_to(self.nav.frame.nearest_cell(lat_e7 / 1e7, lon_e7 / 1e7))
        return S.MAV_RESULT_ACCEPTED

    def guide_to(self, cell: tuple[int, int]) -> None:
        self.guided_target = cell
        target = self.nav.resolve(cell)
        if self.at(target):
            self.on_reached(target, "destination")

    def set_home(self, use_current: bool, pos) -> int:
        if use_current:
            self.home_cell = (self.rover.obs.x, self.rover.obs.y)
        elif pos is None:
            return S.MAV_RESULT_DENIED
        else:
            self.home_cell = self.nav.frame.nearest_cell(pos[0] / 1e7, pos[1] / 1e7)
        self.announce(S.MAVLINK_MSG_ID_HOME_POSITION)
        return S.MAV_RESULT_ACCEPTED

    def pause_continue(self, cont: bool) -> int:
        return self.set_mode(RoverMode.AUTO if cont else RoverMode.HOLD)

    def reset_episode(self) -> int:
        seed = self.params.get_int("SIM_SEED")
        self.reset(seed)
        self.outbox.text(S.MAV_SEVERITY_NOTICE, f"New episode, seed {seed}")
        self._heartbeat_now()
        self.publish(self.now())
        return S.MAV_RESULT_ACCEPTED
