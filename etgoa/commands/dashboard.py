"""`etgoa dashboard`: a live web page of the fleet on the zenoh feed (docs/dashboard.md).

The zenoh side is `etgoa gcs`'s, `etgoa.ground_station` (liveliness, status for late joiners,
gap repair), with the same flags; every message is folded into a `Fleet` and the changed vehicle
is pushed to the open pages as a server-sent event. The page is served on loopback
(127.0.0.1:8080) unless `--http` names another address and `--allow-remote` says so.
"""
from __future__ import annotations

import argparse
import ipaddress
import sys
import threading
import time

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import add_zenoh_arguments
from etgoa.dashboard.fleet import Fleet, Vehicle
from etgoa.dashboard.server import Hub, serve
from etgoa.ground_station import GroundStation, connect, feed_target, install_signal_handlers, messages

DEFAULT_HTTP = "127.0.0.1:8080"


def parse_http(text: str, allow_remote: bool = False) -> tuple[str, int]:
    """(host, port) from HOST:PORT ([v6]:PORT too); ValueError for a bad one, or a non-loopback
    host without `allow_remote` (the page has no login: keep it on this machine by default)."""
    host, sep, port_text = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"--http must be HOST:PORT, e.g. {DEFAULT_HTTP}: {text!r}")
    if host != "localhost":
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            raise ValueError(f"--http host must be an IP address or localhost: {host!r}") from None
        if not loopback and not allow_remote:
            raise ValueError(f"--http {text} is not a loopback address: the dashboard has no access control; "
                             "add --allow-remote to serve it to other machines")
    return host, int(port_text)


def spec_mission(path: str) -> dict:
    """The map a spec file describes, in the form the feed's `mission` message folds to."""
    from mission_specs import load_spec  # only with --spec: the feed alone needs no spec

    holder = Vehicle("spec")
    holder.mission_fold(fs.mission_payload(load_spec(path)))
    return holder.mission


def relay(fleet: Fleet, hub: Hub, message) -> None:
    """Fold `message` and send what changed: the vehicle's overview line to every page (when it
    changed), its whole state to the pages that detail it (server.py, `detail`)."""
    change = fleet.update(message)
    if change is not None:
        vehicle, line_changed = change
        hub.change(vehicle.name, (lambda: fleet.line(vehicle)) if line_changed else None,
                   lambda: fleet.state(vehicle))


def configure(parser: argparse.ArgumentParser) -> None:
    add_zenoh_arguments(parser)
    parser.add_argument("--http", default=DEFAULT_HTTP, metavar="HOST:PORT",
                        help=f"serve the page here (default {DEFAULT_HTTP}; port 0 picks a free one)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="allow a non-loopback --http address (the page has no login)")
    parser.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                        help="a host name the page may be requested by (besides IP addresses and localhost; "
                             "others get 421, against DNS rebinding); repeatable")
    parser.add_argument("--spec", metavar="FILE.toml",
                        help="mission spec for the map (grid, goals, FOV, SI threshold) of vehicles whose feed "
                             "does not publish its `mission`")
    parser.add_argument("--vehicle", default="*", metavar="ID|*", help="show one vehicle (default: all)")
    parser.add_argument("--prefix", default=fs.DEFAULT_PREFIX, help="root key prefix (default: etgoa)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--replay", metavar="RUN.mcap",
                        help="show a recorded run (etgoa run's DIR/run.mcap, or DIR) with a step slider "
                             "instead of the live feed (no zenoh)")


def main(args: argparse.Namespace) -> int:
    try:
        settings, config, prefix, vehicle = feed_target(args)
        host, port = parse_http(args.http, args.allow_remote)
        default_mission = spec_mission(args.spec) if args.spec else None
    except Exception as exc:  # bad flags, an unreadable spec (SpecError, OSError)
        print(f"etgoa dashboard: {exc}", file=sys.stderr)
        return 2
    if args.replay:
        return replay_main(args, host, port, default_mission)
    fleet = Fleet(default_mission)
    hub = Hub(count=lambda: len(fleet))
    about = {"zenoh": settings.describe(), "keys": f"{prefix}/{vehicle}/", "spec": args.spec,
             "started": time.time()}
    try:
        server = serve(host, port, hub, fleet.snapshot, lambda: about,
                       hosts=frozenset(name.lower() for name in args.allow_host), summaries=fleet.summaries)
    except OSError as exc:
        print(f"etgoa dashboard: cannot serve on {host}:{port}: {exc}", file=sys.stderr)
        return 1
    url_host = f"[{host}]" if ":" in host else host
    print(f"etgoa dashboard: http://{url_host}:{server.server_address[1]}/ "
          f"(zenoh {settings.describe()}, keys {prefix}/{vehicle}/)", flush=True)
    stop = threading.Event()
    restore = install_signal_handlers(stop)
    deadline = time.monotonic() + args.duration if args.duration is not None else None
    session = station = None
    try:
        session = connect(config, settings.describe(), stop, deadline)
        if session is None:
            return 0 if stop.is_set() else 1
        station = GroundStation(session, prefix, vehicle,
                                warn=lambda text: print(text.replace("etgoa gcs", "etgoa dashboard"),
                                                        file=sys.stderr, flush=True)).start()
        for message in messages(station, stop, deadline):
            relay(fleet, hub, message)
        per = ", ".join(f"{v.name} {v.missed}" for v in (fleet.vehicles[n] for n in sorted(fleet.vehicles)))
        print(f"etgoa dashboard: {len(fleet)} vehicles; feed messages missed (seq gaps): {per or 'none seen'}",
              flush=True)
        return 0
    finally:
        hub.close()
        server.shutdown()
        server.server_close()
        if station is not None:
            station.close()
        if session is not None:
            session.close()  # before the interpreter exits (zenoh threads must not outlive it)
        restore()


def replay_main(args: argparse.Namespace, host: str, port: int, default_mission: dict | None) -> int:
    """Serve a recorded run: the page scrubs it through /api/replay (etgoa/dashboard/replay.py)."""
    from pathlib import Path

    from etgoa.dashboard.replay import Replay

    path = Path(args.replay)
    if path.is_dir():
        path = path / "run.mcap"
    try:
        replay = Replay(path, default_mission)
    except RuntimeError as exc:  # the records extra is not installed
        print(f"etgoa dashboard: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # not MCAP, no telemetry: the message names the file
        print(f"etgoa dashboard: {exc}", file=sys.stderr)
        return 2
    hub = Hub()
    about = {"replay": replay.describe(), "keys": ", ".join(replay.vehicles), "started": time.time()}
    try:
        server = serve(host, port, hub, lambda: replay.at(replay.last_step), lambda: about,
                       hosts=frozenset(name.lower() for name in args.allow_host),
                       routes={"/api/replay": replay.route})
    except OSError as exc:
        print(f"etgoa dashboard: cannot serve on {host}:{port}: {exc}", file=sys.stderr)
        return 1
    url_host = f"[{host}]" if ":" in host else host
    print(f"etgoa dashboard: http://{url_host}:{server.server_address[1]}/ (replay of {path}: "
          f"steps {replay.first_step}-{replay.last_step}, {len(replay.messages)} feed messages"
          f"{'' if replay.complete else ', cut short'})", flush=True)
    stop = threading.Event()
    restore = install_signal_handlers(stop)
    try:
        stop.wait(args.duration)
        return 0
    finally:
        hub.close()
        server.shutdown()
        server.server_close()
        restore()
