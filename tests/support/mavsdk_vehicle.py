"""A test vehicle whose MAVLink side is MAVSDK 4.1's server plugins: an autopilot nobody here wrote.

Run it as its own process:

    python -m tests.support.mavsdk_vehicle SPEC --url udpout://127.0.0.1:PORT [--tick 0.1]

Mission, command and parameter protocols are MAVSDK's own state machines (MissionRawServer,
ActionServer, ParamServer); this module only moves a point on the spec's grid: while armed in
MISSION mode it steps one cell per tick toward the current mission item (x first, then y),
and on arriving it calls `set_current_item_complete()` (MAVSDK then sends MISSION_ITEM_REACHED
and advances). Position goes out through TelemetryServer.publish_position (GLOBAL_POSITION_INT),
home through publish_home. It knows no ETGOA dialect: no steps, no hazards, no lockstep.

MAVSDK's C++ log is filtered (`log_subscribe`) to warnings and errors on stderr, so stdout
carries only this module's own lines: `ready`, `mission N items`, `current N`, `armed`, `mode M`,
`at x y`, `reached N`, and `statustext SYS/COMP SEVERITY TEXT` for every STATUSTEXT it receives
(MavlinkDirectServer: what the companion's reports look like to a MAVSDK autopilot).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time


def _say(text: str) -> None:
    print(text, flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("spec")
    p.add_argument("--url", required=True, help="MAVSDK connection URL, e.g. udpout://127.0.0.1:14540")
    p.add_argument("--tick", type=float, default=0.1, help="seconds per cell moved")
    p.add_argument("--start", type=int, nargs=2, default=None, help="start cell (default: the spec's start)")
    args = p.parse_args(argv)

    import mavsdk
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action_server import (
        ActionServer,
        AllowableFlightModes,
        FlightMode,
    )
    from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer
    from mavsdk.plugins.mission_raw_server import MissionRawServer
    from mavsdk.plugins.param_server import ParamServer
    from mavsdk.plugins.telemetry_server import (
        Heading,
        Position,
        TelemetryServer,
        VelocityNed,
    )

    from mission_specs.model.geo import GridFrame
    from mission_specs import load_spec

    def log_filter(level, message, file, line):
        if level >= mavsdk.LogLevel.WARN:
            print(f"mavsdk {level.name}: {message}", file=sys.stderr, flush=True)
        return True  # never MAVSDK's own stdout printing

    mavsdk.log_subscribe(log_filter)
    spec = load_spec(args.spec)
    grid = GridFrame.from_spec(spec)
    lock = threading.Lock()
    state = {"cell": tuple(args.start or spec.world.start), "items": [], "current": None, "armed": False,
             "mode": FlightMode.HOLD, "done": None}

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    sdk.add_any_connection(args.url)
    sc = sdk.server_component()
    mission = MissionRawServer(sc)
    telemetry = TelemetryServer(sc)
    action = ActionServer(sc)
    params = ParamServer(sc)
    direct = MavlinkDirectServer(sc)  # only to show what the companion told us (STATUSTEXT)
    params.provide_param_int("ETGOA_TEST", 1)
    params.provide_param_float("CELL_SIZE", float(spec.world.cell_size_m))
    action.set_armable(True, True)
    action.set_disarmable(True, True)
    action.set_allowable_flight_modes(AllowableFlightModes(can_auto_mode=True, can_guided_mode=True,
                                                           can_stabilize_mode=True, can_auto_rtl_mode=True))

    def on_mission(result, plan, _ud):
        with lock:
            state["items"] = list(plan.mission_items)
            state["done"] = None
        _say(f"mission {len(plan.mission_items)} items ({result.name})")

    def on_current(item, _ud):
        with lock:
            state["current"] = item.seq
            if item.seq != state["done"]:
                state["done"] = None
        _say(f"current {item.seq}")

    def on_arm(result, arm, _ud):
        with lock:
            state["armed"] = bool(arm.arm)
        _say("armed" if arm.arm else "disarmed")

    def on_mode(result, mode, _ud):
        with lock:
            state["mode"] = mode
        _say(f"mode {mode.name}")

    def on_text(msg, _ud):
        try:
            f = json.loads(msg.fields_json)
        except ValueError:
            return
        _say(f"statustext {msg.system_id}/{msg.component_id} {f.get('severity')} {f.get('text')}")

    direct.subscribe_message("STATUSTEXT", on_text)
    mission.subscribe_incoming_mission(on_mission)
    mission.subscribe_current_item_changed(on_current)
    action.subscribe_arm_disarm(on_arm)
    action.subscribe_flight_mode_change(on_mode)

    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    signal.signal(signal.SIGINT, lambda *_: stopping.append(1))
    hlat, hlon = grid.cell_to_latlon(*spec.world.start)
    alt = spec.world.origin_alt_m
    _say("ready")
    next_home = 0.0
    while not stopping:
        t0 = time.monotonic()
        with lock:
            cell, items, cur = state["cell"], state["items"], state["current"]
            driving = state["armed"] and state["mode"] == FlightMode.MISSION
        target = None
        if driving and cur is not None and 0 <= cur < len(items):
            it = items[cur]
            target = grid.nearest_cell(it.x / 1e7, it.y / 1e7)
        if target is not None:
            x, y = cell
            if x != target[0]:
                x += 1 if target[0] > x else -1
            elif y != target[1]:
                y += 1 if target[1] > y else -1
            moved = (x, y) != cell
            with lock:
                state["cell"] = cell = (x, y)
            if moved:
                _say(f"at {x} {y}")
            with lock:
                arrived = cell == target and state["done"] != cur
                if arrived:
                    state["done"] = cur  # once per item: MAVSDK holds on the last one
            if arrived:
                _say(f"reached {cur}")
                mission.set_current_item_complete()
        lat, lon = grid.cell_to_latlon(*cell)
        telemetry.publish_position(Position(lat, lon, alt, 0.0), VelocityNed(0.0, 0.0, 0.0), Heading(0.0))
        if t0 >= next_home:
            telemetry.publish_home(Position(hlat, hlon, alt, 0.0))
            next_home = t0 + 1.0
        time.sleep(max(0.0, args.tick - (time.monotonic() - t0)))
    sdk.destroy()
    return 0


if __name__ == "__main__":
    sys.exit(main())
