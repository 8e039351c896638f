"""`etgoa sitl SPEC`: run the grid rover as a MAVLink 2 autopilot on UDP, TCP or serial links (docs/mavlink.md)."""
from __future__ import annotations

import argparse
import signal
import sys

from sitl_sim.clock import BASE_RATE_HZ

DEFAULT_GCS = "udpout:127.0.0.1:14550"  # PX4 SITL's GCS port: QGroundControl/MAVProxy listen here
DEFAULT_COMPANION = "udpout:127.0.0.1:14540"  # PX4 SITL's onboard/API port: MAVSDK, the companion


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", metavar="SPEC", help="mission-spec TOML file")
    parser.add_argument("--gcs", default=DEFAULT_GCS, metavar="URL",
                        help=f"ground-station link, pymavlink URL or 'none' (default {DEFAULT_GCS})")
    parser.add_argument("--companion", default=DEFAULT_COMPANION, metavar="URL",
                        help=f"onboard/API link, pymavlink URL or 'none' (default {DEFAULT_COMPANION})")
    parser.add_argument("--out", action="append", default=[], metavar="URL",
                        help="an extra link (repeatable), as ArduPilot's and MAVProxy's --out: udpout:H:P, udpin:H:P, "
                             "tcp:H:P, tcpin:H:P, /dev/ttyX,BAUD or MAVSDK's udp://, tcp://, serial:// forms")
    parser.add_argument("--sysid", type=int, default=1, metavar="N", help="MAVLink system id (default 1)")
    parser.add_argument("--speedup", type=float, default=1.0, metavar="X",
                        help=f"steps per second = {BASE_RATE_HZ:g} x X; 0 = as fast as possible (default 1)")
    parser.add_argument("--lockstep", action="store_true",
                        help="take each step only after the companion's ETGOA_STEP_ACK for the previous one")
    parser.add_argument("--obstacle-distance", action="store_true",
                        help="also send ATTITUDE + OBSTACLE_DISTANCE (a 360-degree lidar over the truth's craters) "
                             "with every step's sensing bundle (docs/mavlink.md, Sensing)")
    parser.add_argument("--navigation", choices=("policy", "straight"), default=None,
                        help="how the rover drives to a goal, over the spec's [truth]/[vehicle] navigation: the grid "
                             "policy, or the straight line from where the goal was given as ArduPilot does in AUTO")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="episode seed (default 0)")
    parser.add_argument("--signing-key", metavar="HEX", help="MAVLink 2 signing key, 64 hex digits")
    parser.add_argument("--tlog", metavar="PATH", help="write every frame in and out to this .tlog")
    parser.add_argument("--tlog-links", metavar="PATH",
                        help="beside --tlog, which link and direction each of its frames crossed (etgoa_msgs/mavlink/tlog.py)")
    parser.add_argument("--quiet", action="store_true", help="do not echo status texts on stderr")


def main(args) -> int:
    from etgoa_msgs.mavlink import signing
    from etgoa_msgs.mavlink.open_link import open_link
    from etgoa_msgs.mavlink.tlog import TlogWriter
    from mission_specs.model.policies import spec_policies
    from mission_specs import load_spec_or_report
    from sitl_sim.vehicle import Vehicle

    spec = load_spec_or_report(args.spec)
    if spec is None:
        return 2
    if args.navigation is not None:  # the truth's vehicle only: the spec's [vehicle] stays the agent's model
        from dataclasses import replace

        spec = replace(spec, truth=replace(spec.truth_vehicle, navigation=args.navigation))
    if not 1 <= args.sysid <= 255:
        print("etgoa sitl: --sysid must be 1..255", file=sys.stderr)
        return 2
    if args.speedup < 0:
        print("etgoa sitl: --speedup must be >= 0", file=sys.stderr)
        return 2
    key = None
    if args.signing_key:
        try:
            key = signing.parse_key(args.signing_key)
        except ValueError as e:
            print(f"etgoa sitl: {e}", file=sys.stderr)
            return 2
    links = []
    wanted = [("gcs", "--gcs", args.gcs), ("companion", "--companion", args.companion)]
    wanted += [(f"out{i}", "--out", url) for i, url in enumerate(args.out, 1)]
    for name, flag, url in wanted:
        if not url or url.lower() == "none":
            continue
        try:
            links.append(open_link(name, url, args.sysid))
        except (ValueError, OSError) as e:  # a bad URL, a port in use, no such serial device
            for link in links:
                link.close()
            print(f"etgoa sitl: {flag} {url}: {e}", file=sys.stderr)
            return 2
    if not links:
        print("etgoa sitl: no links (--gcs and --companion are 'none' and no --out)", file=sys.stderr)
        return 2

    if args.tlog_links and not args.tlog:
        print("etgoa sitl: --tlog-links needs --tlog", file=sys.stderr)
        return 2
    tlog = TlogWriter(args.tlog, args.tlog_links, [l.name for l in links]) if args.tlog else None
    log = (lambda text: None) if args.quiet else (lambda text: print(f"sitl[{args.sysid}]: {text}", file=sys.stderr, flush=True))
    vehicle = Vehicle(spec, spec_policies(spec), links, sysid=args.sysid, speedup=args.speedup,
                      lockstep=args.lockstep, seed=args.seed, signing_key=key, tlog=tlog, log=log,
                      obstacles=args.obstacle_distance)
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(1))
    print(f"etgoa sitl: system {args.sysid} ready: {spec.name}, "
          + ", ".join(f"{l.name} {l.endpoint}" for l in links)
          + f", {'lockstep' if args.lockstep else 'real time'}, speedup {args.speedup:g}"
          + (", signed" if key else ""), flush=True)
    try:
        vehicle.serve(stop=lambda: bool(stopping))
    finally:
        if tlog:
            tlog.close()
        for l in links:
            l.close()
        print(f"etgoa sitl: stopped: {vehicle.summary()}", file=sys.stderr, flush=True)
    return 0
