"""The SITL rover: the delivery world behind an ArduPilot-style MAVLink 2 autopilot.

The world (sitl_sim.world) knows cells, hazards and the transition; this module adds what
a rover's autopilot has on top (modes, arming, home, a mission being flown, a guided
target) and ties it to the MAVLink services in sitl_sim.mavlink, each of which does one
job (links, routing, signing, mission, params, commands, streams, telemetry). The world
never imports MAVLink.

One grid step per tick of the StepClock, and only while armed and the episode runs:

    target = navigation target of the mode (AUTO: current mission item, GUIDED: the
             reposition target, RTL: home, HOLD/MANUAL: none = hold)
    obs    = world.step(target)
    -> events (STATUSTEXT), mission progress (MISSION_ITEM_REACHED, MISSION_CURRENT),
       the step's sensing bundle (ETGOA_SENSOR, ETGOA_DETECTIONS, NAMED_VALUE_INT)

Target rule: a target cell within reach_radius of a spec goal drives with that goal's
Q-policy (world.step(goal_index)) and counts as reached when the goal is; any other cell
uses the world's greedy rule (world.step((x, y))). The episode ends after
`episode.steps` steps or when the vehicle breaks; the vehicle then holds, says so, and
keeps answering.
"""
from __future__ import annotations

import math
import select
import time

from . import vehicle_params
from .clock import StepClock
from .geo import GridFrame
from .mavlink import etgoa as dialect
from .mavlink import signing
from .mavlink import telemetry as tm
from .mavlink.commands import CommandService
from .mavlink.links import UdpLink
from .mavlink.mission import MissionItem, MissionProtocol, MissionStore, Peer
from .mavlink.modes import RoverMode, heartbeat, parse_mode
from .mavlink.params import ParamTable, decode_name
from .mavlink.routing import Routes
from .mavlink.statustext import statustext
from .mavlink.streams import StreamTable
from .world import DeliveryWorld

S = dialect  # severities and results: S.MAV_SEVERITY_INFO
COMPID = 1  # the autopilot component (MAVSDK discovers autopilots on component 1 only)
REJECT_TEXT_EVERY_S = 5.0  # at most one "rejected unsigned ..." STATUSTEXT per this period


class Vehicle:
    def __init__(self, spec, policies, links: list[UdpLink], *, sysid: int = 1, speedup: float = 1.0,
                 lockstep: bool = False, seed: int = 0, signing_key: bytes | None = None, tlog=None,
                 log=None, clock=time.monotonic):
        self.spec0 = spec
        self.sysid = sysid
        self.links = links
        self.tlog = tlog
        self.log = log or (lambda text: None)
        self.now = clock
        self.t0 = clock()
        self.frame = GridFrame.from_spec(spec)
        self.world = DeliveryWorld(spec, policies)
        self.clock = StepClock(speedup, lockstep)
        self.routes = Routes(sysid, COMPID)
        for i, link in enumerate(links):
            if signing_key is not None:
                signing.enable(link, signing_key, link_id=i)
            if tlog is not None:
                link.on_frame = tlog.record
        self.streams = {link: StreamTable(self.t0) for link in links}
        self.store = MissionStore()
        self.mission = MissionProtocol(self.store, self._home_item, self._on_mission_stored, self._on_mission_set_current)
        self.commands = CommandService(self)
        self.params = ParamTable(vehicle_params.definitions(spec, sysid, speedup, lockstep, seed),
                                 lambda name, value: vehicle_params.apply(self.params, name, self.world, self.clock))
        self._text_id = 0
        self._reject_seen = 0
        self._reject_text_at = -math.inf
        self.signing = signing_key is not None
        self.errors = 0  # handler exceptions survived (should stay 0; counted so tests can tell)
        self._reset_episode_state(seed)

    # ------------------------------------------------------------------ episode state
    def _reset_episode_state(self, seed: int) -> None:
        self.seed = seed
        self.obs = self.world.reset(seed)
        self.mode = RoverMode.HOLD
        self.armed = False
        self.episode_over = ""  # reason, once over
        self.home_cell = tuple(self.spec0.world.start)
        self.guided_target: tuple[int, int] | None = None
        self.mission_complete = False
        self.store.current = 1 if self.store.has_mission else 0
        self.goal = -1  # goal index driving the current step, -1 none
        self.move = (0, 0)
        self.heading = 0.0
        self.step_dt = 0.0
        self.last_step_wall = None
        self.mx, self.my = float(self.obs.x), float(self.obs.y)
        self.params.set("SIM_STEP", 0, force=True)
        self.clock.reset(0)

    @property
    def running(self) -> bool:
        return self.armed and not self.episode_over

    # ------------------------------------------------------------------ sending
    def _send(self, msg, to=None) -> None:
        """to: None = every link, a Peer = its link, a link = that link."""
        if isinstance(to, Peer):
            to = to.link
        for link in (self.links if to is None else (to,)):
            link.send(msg)

    def _sendall(self, pairs) -> None:
        for msg, to in pairs:
            self._send(msg, to)

    def text(self, severity: int, text: str) -> None:
        self._text_id = self._text_id % 65535 + 1
        for m in statustext(severity, text, self._text_id):
            self._send(m)
        self.log(text)

    def _heartbeat_now(self) -> None:
        self._send(self.build_message(dialect.MAVLINK_MSG_ID_HEARTBEAT))

    def _mission_current_now(self) -> None:
        self._send(self.build_message(dialect.MAVLINK_MSG_ID_MISSION_CURRENT))

    # ------------------------------------------------------------------ snapshot for telemetry
    def snapshot(self) -> tm.Snapshot:
        cs = self.frame.cell_size_m
        north, east = self.my * cs, self.mx * cs
        lat, lon = self.frame.ned_to_latlon(north, east)
        hx, hy = self.home_cell
        hlat, hlon = self.frame.cell_to_e7(hx, hy)
        # wall-clock speed of the last move; capped to what int16 cm/s fields can carry at high speedups
        speed = min(cs / self.step_dt, 300.0) if (self.step_dt > 0 and self.move != (0, 0)) else 0.0
        heading = {(1, 0): 90.0, (-1, 0): 270.0, (0, 1): 0.0, (0, -1): 180.0}.get(self.move, self.heading)
        self.heading = heading  # a held rover keeps facing where it last went
        if self.store.has_mission:
            total = self.store.last_seq
            state = (S.MISSION_STATE_COMPLETE if self.mission_complete else
                     S.MISSION_STATE_ACTIVE if (self.mode == RoverMode.AUTO and self.armed) else
                     S.MISSION_STATE_PAUSED if self.store.current > 1 else S.MISSION_STATE_NOT_STARTED)
        else:
            total, state = 65535, S.MISSION_STATE_NO_MISSION
        mmode = 1 if self.mode == RoverMode.AUTO else 2  # MISSION_CURRENT.mission_mode: 1 in mission mode, 2 suspended
        return tm.Snapshot(
            time_boot_ms=int((self.now() - self.t0) * 1000) & 0xFFFFFFFF,
            lat_e7=round(lat * 1e7), lon_e7=round(lon * 1e7), alt_amsl_m=self.frame.origin_alt_m,
            north_m=north, east_m=east, vn=speed * self.move[1], ve=speed * self.move[0], heading_deg=heading,
            home_lat_e7=hlat, home_lon_e7=hlon, home_alt_m=self.frame.origin_alt_m,
            home_north_m=hy * cs, home_east_m=hx * cs, armed=self.armed, moving=self.move != (0, 0),
            mission_seq=self.store.current, mission_total=total, mission_state=state, mission_mode=mmode,
            errors_comm=sum(l.stats.rx_bad + l.stats.rx_rejected for l in self.links), sysid=self.sysid)

    def build_message(self, msg_id: int):
        """The message a REQUEST_MESSAGE or a stream wants now, or None if we do not produce it."""
        if msg_id == dialect.MAVLINK_MSG_ID_HEARTBEAT:
            status = (S.MAV_STATE_CRITICAL if self.obs.broken else
                      S.MAV_STATE_ACTIVE if self.armed else S.MAV_STATE_STANDBY)
            return heartbeat(self.mode, self.armed, status)
        if msg_id == dialect.MAVLINK_MSG_ID_ETGOA_SENSOR:
            return self._bundle()[0]
        b = tm.BUILDERS.get(msg_id)
        return b(self.snapshot()) if b else None

    # ------------------------------------------------------------------ sensing
    def _flags(self) -> int:
        o = self.obs
        f = 0
        f |= S.ETGOA_SENSOR_FLAGS_IN_DUST if o.in_dust else 0
        f |= S.ETGOA_SENSOR_FLAGS_CRATER_HIT if o.crater_hit else 0
        f |= S.ETGOA_SENSOR_FLAGS_REACHED if o.reached else 0
        f |= S.ETGOA_SENSOR_FLAGS_BROKEN if o.broken else 0
        f |= S.ETGOA_SENSOR_FLAGS_EPISODE_OVER if self.episode_over else 0
        f |= S.ETGOA_SENSOR_FLAGS_LOCKSTEP if self.clock.lockstep else 0
        f |= S.ETGOA_SENSOR_FLAGS_ARMED if self.armed else 0
        return f

    def _bundle(self) -> list:
        ms = int((self.now() - self.t0) * 1000) & 0xFFFFFFFF
        return tm.sensing_bundle(ms, self.obs, self.mx, self.my, self._flags(), self.goal)

    def _publish(self, now: float) -> None:
        for m in self._bundle():
            self._send(m)
        self.clock.on_publish(now)

    def _measure(self) -> tuple[float, float]:
        """Reported position: the true cell, plus Gaussian noise inside dust (sigma in metres)."""
        o = self.obs
        sigma = self.params["SIM_DUST_POS_NS"] / self.frame.cell_size_m
        if o.in_dust and sigma > 0:
            nx, ny = self.world.sensor_rng.normal(0.0, sigma, 2)
            return o.x + float(nx), o.y + float(ny)
        return float(o.x), float(o.y)

    # ------------------------------------------------------------------ navigation
    def _resolve(self, cell: tuple[int, int]):
        """World target for a cell: the nearest spec goal within reach_radius, else the cell itself."""
        reach = self.world.spec.world.reach_radius
        best, best_d = None, math.inf
        for i, g in enumerate(self.spec0.goals):
            d = math.hypot(g.x - cell[0], g.y - cell[1])
            if d <= reach and d < best_d:
                best, best_d = i, d
        return best if best is not None else cell

    def _within_reach(self, target) -> bool:
        if isinstance(target, int):
            g = self.spec0.goals[target]
            tx, ty = g.x, g.y
        else:
            tx, ty = target
        return math.hypot(self.obs.x - tx, self.obs.y - ty) <= self.world.spec.world.reach_radius

    def _item_cell(self, item: MissionItem) -> tuple[int, int]:
        if item.command == S.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.home_cell
        if item.frame in (S.MAV_FRAME_LOCAL_NED,):
            fx, fy = self.frame.ned_to_cell(item.x / 1e4, item.y / 1e4)
            return self.frame.clip(round(fx), round(fy))
        return self.frame.clip(*map(round, self.frame.e7_to_cell(item.x, item.y)))

    def _nav_target(self):
        """(world target or None, label) for the current mode."""
        if self.mode == RoverMode.AUTO and self.store.has_mission and not self.mission_complete:
            item = self.store.items[self.store.current]
            if item.is_positional:
                return self._resolve(self._item_cell(item)), f"waypoint {self.store.current}"
            return None, ""
        if self.mode == RoverMode.GUIDED and self.guided_target is not None:
            return self._resolve(self.guided_target), "destination"
        if self.mode == RoverMode.RTL:
            return self._resolve(self.home_cell), "home"
        return None, ""

    def _announce_reached(self, target, label: str) -> None:
        if isinstance(target, int):
            self.text(S.MAV_SEVERITY_INFO, f"Reached goal {self.spec0.goals[target].name} ({label})")
        else:
            self.text(S.MAV_SEVERITY_INFO, f"Reached {label}")

    def _on_reached(self, target, label: str) -> None:
        self._announce_reached(target, label)
        if self.mode == RoverMode.AUTO:
            self._send(dialect.MAVLink_mission_item_reached_message(self.store.current))
            self._activate(self.store.current + 1)
        elif self.mode == RoverMode.GUIDED:
            self.guided_target = None  # arrived: hold here, still in GUIDED
        elif self.mode == RoverMode.RTL:
            self._set_mode(RoverMode.HOLD)

    def _activate(self, seq: int) -> None:
        """Make `seq` the current item, skipping items the rover does not drive to; finish at the end."""
        items = self.store.items
        while seq <= self.store.last_seq and not items[seq].is_positional:
            seq += 1  # DO_/CONDITION_ items: nothing to do for a grid rover (docs/mavlink.md)
        if seq > self.store.last_seq:
            self.mission_complete = True
            self._mission_current_now()
            self.text(S.MAV_SEVERITY_INFO, "Mission complete")
            self._set_mode(RoverMode.HOLD)
            return
        self.store.current = seq
        self._mission_current_now()
        target = self._resolve(self._item_cell(items[seq]))
        if self._within_reach(target):  # already there: reached without a step
            self._on_reached(target, f"waypoint {seq}")

    # ------------------------------------------------------------------ the step
    def _step(self, now: float) -> None:
        target, label = self._nav_target()
        was_in_dust = self.obs.in_dust
        hazards_before = self.world.hazards
        self.goal = target if isinstance(target, int) else -1
        x0, y0 = self.obs.x, self.obs.y
        self.obs = obs = self.world.step(target)
        if obs.reached:
            # The world ends an episode at the first reach (the paper's delivery); a mission
            # goes on to its next item, so the vehicle clears the flag and keeps stepping.
            self.world.continue_after_reach()
        self.move = (obs.x - x0, obs.y - y0)
        if self.last_step_wall is not None:
            self.step_dt = now - self.last_step_wall
        self.last_step_wall = now
        self.mx, self.my = self._measure()
        self.params.set("SIM_STEP", obs.step, force=True)
        self.clock.on_step(now, obs.step)
        # events, in the order they happened within the step
        if self.world.hazards is not hazards_before:
            fired = [e.action for e in self.world.spec.events if e.step == obs.step]
            self.text(S.MAV_SEVERITY_NOTICE, f"Map event at step {obs.step}: {', '.join(fired) or 'changed'}")
        if obs.crater_hit:
            self.text(S.MAV_SEVERITY_WARNING, f"Crater hit {obs.hits}/{self.world.spec.vehicle.breaking_hits}")
        if obs.in_dust and not was_in_dust:
            self.text(S.MAV_SEVERITY_NOTICE, "Entered dust")
        elif was_in_dust and not obs.in_dust:
            self.text(S.MAV_SEVERITY_INFO, "Left dust")
        if obs.broken:
            self.text(S.MAV_SEVERITY_CRITICAL, f"Vehicle broken: {obs.hits} crater hits")
        elif target is not None and obs.reached:
            self._on_reached(target, label)
        if obs.broken:
            self._end_episode("vehicle broken")
        elif obs.step >= self.world.spec.episode.steps:
            self._end_episode("last step")
        self._publish(now)

    def _end_episode(self, reason: str) -> None:
        self.episode_over = reason
        self._set_mode(RoverMode.HOLD)
        self.text(S.MAV_SEVERITY_NOTICE, f"Episode over at step {self.obs.step} ({reason}); holding")

    # ------------------------------------------------------------------ autopilot API (commands call these)
    def _set_mode(self, mode: RoverMode) -> int:
        if mode == RoverMode.AUTO:
            if not self.store.has_mission:
                self.text(S.MAV_SEVERITY_WARNING, "Mode change to AUTO failed: no mission")
                return S.MAV_RESULT_FAILED
            prev = self.mode
            self.mode = mode
            if self.mission_complete or self.store.current < 1:
                self.mission_complete = False
                self._activate(1)
            elif prev != RoverMode.AUTO:
                self._activate(self.store.current)
        else:
            self.mode = mode
        if mode != RoverMode.GUIDED:
            self.guided_target = None
        self._heartbeat_now()  # clients learn the mode without waiting a second
        return S.MAV_RESULT_ACCEPTED

    def set_mode(self, mode: RoverMode) -> int:
        return self._set_mode(mode)

    def arm(self, armed: bool, force: bool) -> int:
        if armed == self.armed:
            return S.MAV_RESULT_ACCEPTED
        if armed and self.episode_over:
            self.text(S.MAV_SEVERITY_WARNING, f"Arm: episode over ({self.episode_over}); reboot for a new one")
            return S.MAV_RESULT_DENIED
        self.armed = armed
        if armed:
            self.clock.start(self.now())
        self.text(S.MAV_SEVERITY_INFO, "Armed" if armed else "Disarmed")
        self._heartbeat_now()
        return S.MAV_RESULT_ACCEPTED

    def reposition(self, lat_e7: int, lon_e7: int, change_mode: bool) -> int:
        if self.mode != RoverMode.GUIDED:
            if not change_mode:
                self.text(S.MAV_SEVERITY_WARNING, "Reposition refused: not in GUIDED")
                return S.MAV_RESULT_DENIED
            self._set_mode(RoverMode.GUIDED)
        self._guide_to(self.frame.nearest_cell(lat_e7 / 1e7, lon_e7 / 1e7))
        return S.MAV_RESULT_ACCEPTED

    def _guide_to(self, cell: tuple[int, int]) -> None:
        self.guided_target = cell
        target = self._resolve(cell)
        if self._within_reach(target):
            self._on_reached(target, "destination")

    def mission_start(self, first: int, last: int) -> int:
        if not self.store.has_mission:
            self.text(S.MAV_SEVERITY_WARNING, "Mission start refused: no mission")
            return S.MAV_RESULT_FAILED
        self.mission_complete = False
        self.store.current = first if 1 <= first <= self.store.last_seq else 1
        if self.mode == RoverMode.AUTO:
            self._activate(self.store.current)
            return S.MAV_RESULT_ACCEPTED
        return self._set_mode(RoverMode.AUTO)

    def set_mission_current(self, seq: int, reset: bool) -> int:
        if not self.store.has_mission:
            self.text(S.MAV_SEVERITY_WARNING, "Set current item refused: no mission")
            return S.MAV_RESULT_DENIED
        if seq == -1:
            seq = 1 if reset else self.store.current
        seq = max(seq, 1)  # item 0 is home, never flown
        if seq > self.store.last_seq:
            self.text(S.MAV_SEVERITY_WARNING, f"Set current item refused: no item {seq}")
            return S.MAV_RESULT_DENIED
        self.mission_complete = False
        self.store.current = seq
        if self.mode == RoverMode.AUTO:
            self._activate(seq)
        else:
            self._mission_current_now()
        return S.MAV_RESULT_ACCEPTED

    def _on_mission_set_current(self, seq: int) -> list:
        self.set_mission_current(seq, False)  # MISSION_SET_CURRENT: answered by MISSION_CURRENT or STATUSTEXT
        return []

    def set_home(self, use_current: bool, pos) -> int:
        if use_current:
            self.home_cell = (self.obs.x, self.obs.y)
        elif pos is None:
            return S.MAV_RESULT_DENIED
        else:
            self.home_cell = self.frame.nearest_cell(pos[0] / 1e7, pos[1] / 1e7)
        self._send(self.build_message(dialect.MAVLINK_MSG_ID_HOME_POSITION))
        return S.MAV_RESULT_ACCEPTED

    def pause_continue(self, cont: bool) -> int:
        return self._set_mode(RoverMode.AUTO if cont else RoverMode.HOLD)

    def set_message_interval(self, link, msg_id: int, interval_us: float) -> bool:
        return self.streams[link].set_interval(msg_id, interval_us, self.now())

    def message_interval(self, link, msg_id: int) -> int:
        return self.streams[link].interval_us(msg_id)

    def reset_episode(self) -> int:
        seed = self.params.get_int("SIM_SEED")
        self._reset_episode_state(seed)
        self.text(S.MAV_SEVERITY_NOTICE, f"New episode, seed {seed}")
        self._heartbeat_now()
        self._publish(self.now())
        return S.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ mission store callbacks
    def _home_item(self) -> MissionItem:
        lat, lon = self.frame.cell_to_e7(*self.home_cell)
        return MissionItem(0, S.MAV_FRAME_GLOBAL_INT, S.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat, lon,
                           self.frame.origin_alt_m)

    def _on_mission_stored(self) -> None:
        self.mission_complete = False
        if self.mode == RoverMode.AUTO:
            if self.store.has_mission:
                self._activate(1)
            else:
                self._set_mode(RoverMode.HOLD)
        self._mission_current_now()

    # ------------------------------------------------------------------ receiving
    def handle(self, msg, link: UdpLink) -> None:
        self.routes.learn(msg, link)
        local, forward = self.routes.decide(msg, link, self.links)
        if forward:
            raw = msg.get_msgbuf()
            for other in forward:
                other.send_frame(raw)
        if not local or (msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == COMPID):
            return
        handler = self._DISPATCH.get(msg.get_type())
        if handler is None:
            return
        peer = Peer(link, msg.get_srcSystem(), msg.get_srcComponent())
        try:
            handler(self, msg, peer)
        except Exception as e:  # hostile field values must not take the vehicle down
            self.errors += 1
            self.log(f"error handling {msg.get_type()}: {e!r}")

    def _h_command(self, m, peer):
        self._sendall(self.commands.handle(m, peer))

    def _h_mission(self, m, peer):
        self._sendall(self.mission.handle(m, peer, self.now()))

    def _h_set_mode(self, m, peer):
        mode = parse_mode(m.custom_mode) if m.base_mode & S.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
        result = S.MAV_RESULT_DENIED if mode is None else self._set_mode(mode)
        # ArduPilot acknowledges SET_MODE with a COMMAND_ACK whose command is the message id
        self._send(dialect.MAVLink_command_ack_message(dialect.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                       peer.sysid, peer.compid), peer)

    def _h_param_list(self, m, peer):
        for name in self.params.order:
            self._send(self.params.value_msg(name), peer)

    def _h_param_read(self, m, peer):
        name = self.params.lookup(m.param_id, m.param_index)
        if name is not None:
            self._send(self.params.value_msg(name), peer)

    def _h_param_set(self, m, peer):
        name = decode_name(m.param_id)
        if name not in self.params.defs:
            return  # unknown: no answer, as ArduPilot
        ok, why = self.params.set(name, m.param_value)
        if ok:
            self._send(self.params.value_msg(name))  # everyone learns the new value
        else:
            self.text(S.MAV_SEVERITY_WARNING, f"Param {name} not set: {why}")
            self._send(self.params.value_msg(name), peer)  # the value in force: "no"

    def _h_position_target_global(self, m, peer):
        if self.mode != RoverMode.GUIDED or m.type_mask & 0b111 == 0b111:
            return  # only positions, only in GUIDED (ArduPilot ignores it otherwise)
        self._guide_to(self.frame.nearest_cell(m.lat_int / 1e7, m.lon_int / 1e7))

    def _h_position_target_local(self, m, peer):
        if self.mode != RoverMode.GUIDED or m.type_mask & 0b111 == 0b111:
            return
        if m.coordinate_frame != S.MAV_FRAME_LOCAL_NED:
            return
        fx, fy = self.frame.ned_to_cell(m.x, m.y)
        self._guide_to(self.frame.clip(round(fx), round(fy)))

    def _h_step_ack(self, m, peer):
        self.clock.on_ack(m.step)

    def _h_timesync(self, m, peer):
        if m.tc1 == 0:  # a request: answer with our time, echo theirs
            self._send(dialect.MAVLink_timesync_message(time.monotonic_ns(), m.ts1), peer)

    _DISPATCH = {
        "COMMAND_LONG": _h_command,
        "COMMAND_INT": _h_command,
        "SET_MODE": _h_set_mode,
        "PARAM_REQUEST_LIST": _h_param_list,
        "PARAM_REQUEST_READ": _h_param_read,
        "PARAM_SET": _h_param_set,
        "SET_POSITION_TARGET_GLOBAL_INT": _h_position_target_global,
        "SET_POSITION_TARGET_LOCAL_NED": _h_position_target_local,
        "ETGOA_STEP_ACK": _h_step_ack,
        "TIMESYNC": _h_timesync,
    }
    _DISPATCH.update(dict.fromkeys(MissionProtocol._HANDLERS, _h_mission))

    # ------------------------------------------------------------------ the loop
    def poll(self, now: float) -> float:
        """Do everything due at `now`; return when something is next due."""
        for link, table in self.streams.items():
            for msg_id in table.due(now):
                try:
                    msg = self.build_message(msg_id)
                    if msg is not None:
                        link.send(msg)
                except Exception as e:  # a telemetry bug must not stop the clock or the other streams
                    self.errors += 1
                    self.log(f"error sending stream {msg_id}: {e!r}")
        self._sendall(self.mission.poll(now))
        if self.clock.step_due(now, self.running):
            try:
                self._step(now)
            except Exception as e:  # a simulator bug: say so and stop the episode rather than the process
                self.errors += 1
                self.log(f"error in step {self.obs.step + 1}: {e!r}")
                if not self.episode_over:
                    self._end_episode(f"internal error: {type(e).__name__}")
                self._publish(now)
        elif now >= self.clock.next_publish_at():
            self._publish(now)
        self._report_rejections(now)
        return min(min(t.next_deadline() for t in self.streams.values()), self.mission.next_deadline(),
                   self.clock.next_step_at(self.running), self.clock.next_publish_at())

    def _report_rejections(self, now: float) -> None:
        if not self.signing:
            return
        total = sum(l.stats.rx_rejected for l in self.links)
        if total != self._reject_seen:
            self.params.set("SIM_SIG_REJECT", total, force=True)
            if now - self._reject_text_at >= REJECT_TEXT_EVERY_S:
                self._reject_text_at = now
                self.text(S.MAV_SEVERITY_WARNING, f"Signing: rejected {total - self._reject_seen} unsigned/bad message(s)")
                self._reject_seen = total

    def serve(self, stop=lambda: False) -> None:
        """Run until stop() is true: receive, handle, poll, sleep until the next deadline."""
        self._heartbeat_now()
        self._publish(self.now())
        while not stop():
            now = self.now()
            deadline = self.poll(now)
            timeout = min(max(deadline - self.now(), 0.0), 0.2)
            try:
                ready, _, _ = select.select(self.links, [], [], timeout)
            except InterruptedError:
                continue
            for link in ready:
                for msg in link.receive():
                    try:
                        self.handle(msg, link)
                    except Exception as e:  # routing a hostile frame must not end the loop either
                        self.errors += 1
                        self.log(f"error routing {msg.get_type()}: {e!r}")
            if self.tlog is not None:
                self.tlog.flush()

    def summary(self) -> str:
        parts = [f"step {self.obs.step}", f"hits {self.obs.hits}", f"mode {self.mode.name}",
                 f"cancelled uploads {self.mission.cancelled_uploads}", f"handler errors {self.errors}"]
        for l in self.links:
            s = l.stats
            parts.append(f"{l.name}: rx {s.rx_messages} bad {s.rx_bad} unknown {s.rx_unknown} "
                         f"rejected {s.rx_rejected} tx {s.tx_messages}")
        return "; ".join(parts)
