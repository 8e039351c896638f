"""`etgoa companion SPEC`: the onboard ET-GOA companion next to a MAVLink vehicle."""
from __future__ import annotations

import argparse
import logging
import signal
import sys

from companion.live.authority import AUTHORITIES, COMMAND
from companion.live.stopping import ON_STOP
from companion.sensing import SOURCES
from mission_specs import NAVIGATIONS, STRATEGIES, load_spec_or_report

# the vehicle is someone else's unless it is the project's SITL (companion/world_check.py)
FOREIGN_AUTHORITY = "advise"


def configure(p):
    from etgoa_msgs.zenoh_config import add_zenoh_arguments

    p.add_argument("spec", help="mission-spec file: goals, a-priori map, assessment settings (never the truth)")
    p.add_argument("--connect", default="udpin:127.0.0.1:14540",
                   help="vehicle link: udpin:H:P, udpout:H:P, tcp:H:P, tcpin:H:P, /dev/ttyX,BAUD or MAVSDK's "
                        "udp://, tcp://, serial:// forms (default: %(default)s, the SITL's onboard stream)")
    p.add_argument("--vehicle-id", default=None, help="name on the zenoh feed (default: sysid<N>)")
    p.add_argument("--strategy", choices=STRATEGIES, help="override the spec's assessment strategy")
    p.add_argument("--seed", type=_seed, default=0,
                   help="episode seed: fixes the a-priori map and the rollouts; must match the vehicle's "
                        "ETGOA_SEED, or 'auto' to adopt it")
    p.add_argument("--signing-key", help="MAVLink 2 signing key, 64 hex digits")
    p.add_argument("--log", help="assessment log (JSONL, one record per assessment, flushed per record)")
    p.add_argument("--no-feed", action="store_true", help="do not open a zenoh session")
    p.add_argument("--prefix", default="etgoa", help="zenoh key prefix (keys are PREFIX/<vehicle-id>/...)")
    p.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the autopilot's heartbeat")
    p.add_argument("--link-timeout", type=float, default=None, metavar="S",
                   help="the link is lost after S seconds without any message from the vehicle (default 2.0: "
                        "frames at 5+ Hz and 1 Hz heartbeats survive 30 %% loss; lost within 3 s)")
    p.add_argument("--quiet", action="store_true")
    # where hazards come from and who makes the steps (companion/sensing, companion/live/steps.py)
    p.add_argument("--sensing", choices=SOURCES, default="etgoa",
                   help="detections: the vehicle's ETGOA frames (default), a hazard map at the reported position "
                        "(virtual), a perception process on zenoh key PREFIX/<vehicle-id>/detections, or the "
                        "vehicle's standard OBSTACLE_DISTANCE / DISTANCE_SENSOR ranges (obstacle)")
    p.add_argument("--navigation", choices=NAVIGATIONS, default=None,
                   help="how the rollouts drive to a goal, over the spec's [vehicle] navigation: the grid policy "
                        "(policy) or the straight line from where the goal was given, as ArduPilot and PX4 do in "
                        "AUTO (straight); docs/spec-format.md")
    p.add_argument("--obstacle-dust", choices=("auto", "prior"), default="auto",
                   help="--sensing obstacle: where dust comes from (a rangefinder sees none): the vehicle's ETGOA "
                        "frame when it sends one (auto, default), or the a-priori map only (prior)")
    p.add_argument("--sensing-map", metavar="FILE", help="--sensing virtual: hazard map file (JSON/TOML, "
                   "docs/vehicles.md); default: the spec's a-priori map for --seed")
    p.add_argument("--step-timeout", type=float, default=1.0, metavar="S",
                   help="a vehicle without ETGOA frames: a step on each new grid cell, or after S s in one (armed)")
    p.add_argument("--goal-by", choices=("mission", "reposition"), default="mission",
                   help="change goals by mission upload (AUTO) or MAV_CMD_DO_REPOSITION (GUIDED)")
    # how far it acts on the vehicle (companion/live/authority.py, docs/vehicles.md)
    p.add_argument("--authority", choices=AUTHORITIES, default=None,
                   help="advise: report only; propose: announce each goal and wait for the operator's MAV_CMD_USER_1; "
                        "command: REPLACE the vehicle's mission with [home, goal] and drive it (default: command on "
                        "the project's own SITL, advise on any other vehicle)")
    p.add_argument("--arm", action=argparse.BooleanOptionalAction, default=None,
                   help="may the companion arm the vehicle when it drives it (default: yes on the project's SITL, "
                        "no elsewhere: the operator arms)")
    p.add_argument("--component-id", type=int, default=191, metavar="ID",
                   help="the companion's MAVLink component id, 191..194 (MAV_COMP_ID_ONBOARD_COMPUTER1..4)")
    p.add_argument("--confidence-rate", type=float, default=1.0, metavar="HZ",
                   help="NAMED_VALUE_FLOAT confidence rate for graphs (default 1; 0: only at assessments)")
    # an always-on companion (companion/service.py, companion/config_file.py, docs/vehicles.md)
    p.add_argument("--on-stop", choices=ON_STOP, default="auto",
                   help="on SIGINT/SIGTERM: hold the vehicle, leave it as it is, or auto (default): hold it only "
                        "if this companion armed it")
    p.add_argument("--service", action="store_true",
                   help="stay up: after an episode wait for the next, after a failed link reconnect with backoff")
    p.add_argument("--max-restarts", type=int, default=None, metavar="N",
                   help="--service: give up (exit 1) after N reconnects (default: never)")
    p.add_argument("--prior", metavar="FILE", default=None,
                   help="the belief's prior file (default: the spec's [belief] prior, mission_specs/priors/shipped.toml "
                        "unless it names another); values the spec's [belief] sets itself still win")
    p.add_argument("--config", metavar="FILE", help="TOML file of flags (keys: the long flag names); flags override it")
    p.add_argument("--log-file", metavar="FILE", help="also log to FILE, rotated at --log-max-mb (5 old files kept)")
    p.add_argument("--log-max-mb", type=float, default=10.0, metavar="N", help="rotate --log-file at N MB (default 10)")
    add_zenoh_arguments(p)


def parse(parser, argv):
    from companion.config_file import parse as parse_with_config

    return parse_with_config(parser, argv)


def _seed(text: str):
    """--seed N or --seed auto (None: the vehicle's ETGOA_SEED)."""
    return None if text.strip().lower() == "auto" else int(text)


def _logging(args) -> None:
    fmt = "%(asctime)s companion %(levelname)s %(message)s"
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format=fmt, stream=sys.stderr)
    if args.log_file:  # a service's own log: journald may be absent, and a disk must not fill up
        from logging.handlers import RotatingFileHandler

        h = RotatingFileHandler(args.log_file, maxBytes=int(args.log_max_mb * 1e6), backupCount=5)
        h.setFormatter(logging.Formatter(fmt))
        logging.getLogger().addHandler(h)


def main(args) -> int:
    if not 0.01 <= args.log_max_mb <= 1e5:  # NaN fails too
        print(f"etgoa companion: --log-max-mb must be 0.01..100000, got {args.log_max_mb}", file=sys.stderr)
        return 2
    if args.max_restarts is not None and args.max_restarts < 0:
        print(f"etgoa companion: --max-restarts must be 0 or more, got {args.max_restarts}", file=sys.stderr)
        return 2
    try:
        _logging(args)
    except OSError as e:
        print(f"etgoa companion: --log-file {args.log_file}: {e.strerror or e}", file=sys.stderr)
        return 2
    spec = load_spec_or_report(args.spec)
    if spec is None:
        return 2
    from companion.vehicle_link import LINK_TIMEOUT_S, LinkError, VehicleLink
    from etgoa_msgs.mavlink.signing import parse_key
    from mission_specs.model.agent_view import AgentView

    if args.navigation is not None:  # the autopilot it rides, when the spec does not say
        from dataclasses import replace

        # on the spec, not only the view: everything the companion derives from it (the settings'
        # view, the warm-up) must ride the same autopilot; the world fingerprint leaves [vehicle] out
        spec = replace(spec, vehicle=replace(spec.vehicle, navigation=args.navigation))
    from mission_specs.priors import PriorError, read_prior, with_prior

    try:
        spec = with_prior(spec, args.prior)
        prior = read_prior(spec.belief.prior_path)
    except PriorError as e:
        print(f"etgoa companion: --prior: {e}", file=sys.stderr)
        return 2
    view = AgentView.of(spec)  # all the companion may know of the mission: never the truth
    key = None
    if args.signing_key:
        try:
            key = parse_key(args.signing_key)
        except ValueError as e:
            print(f"etgoa companion: --signing-key: {e}", file=sys.stderr)
            return 2
    feed_config = None
    try:  # bad flags fail now, not after the vehicle appeared
        from etgoa_msgs.feed_schema import check_chunk, check_prefix

        if args.vehicle_id is not None:
            check_chunk(args.vehicle_id)
        check_prefix(args.prefix)
        if not args.no_feed:
            from etgoa_msgs.zenoh_config import config_from_args

            feed_config = config_from_args(args, "companion")
        if args.sensing_map and args.sensing != "virtual":
            raise ValueError("--sensing-map needs --sensing virtual")
        if args.sensing == "zenoh" and feed_config is None:
            raise ValueError("--sensing zenoh needs a zenoh session (not with --no-feed)")
        if args.sensing_map:
            from companion.sensing.virtual import load_map

            load_map(args.sensing_map, view)  # a bad map file stops us before the vehicle
    except ValueError as e:
        print(f"etgoa companion: {e}", file=sys.stderr)
        return 2
    from companion.warmup import warm
    from mission_specs.model.policies import spec_policies

    timeout = LINK_TIMEOUT_S if args.link_timeout is None else args.link_timeout
    if not 0.1 <= timeout <= 3600:  # NaN fails too
        print(f"etgoa companion: --link-timeout must be 0.1..3600 s, got {args.link_timeout}", file=sys.stderr)
        return 2
    if not 0.05 <= args.step_timeout <= 3600:  # NaN fails too
        print(f"etgoa companion: --step-timeout must be 0.05..3600 s, got {args.step_timeout}", file=sys.stderr)
        return 2
    if not 191 <= args.component_id <= 194:
        print(f"etgoa companion: --component-id must be 191..194 (an onboard computer), got {args.component_id}",
              file=sys.stderr)
        return 2
    if not 0 <= args.confidence_rate <= 50:  # NaN fails too
        print(f"etgoa companion: --confidence-rate must be 0..50 Hz, got {args.confidence_rate}", file=sys.stderr)
        return 2
    def open_link():
        return VehicleLink(args.connect, signing_key=key, link_timeout=timeout, compid=args.component_id)

    try:
        link = open_link()
    except (ValueError, OSError) as e:
        print(f"etgoa companion: --connect {args.connect}: {e}", file=sys.stderr)
        return 2
    # after the link is open, so a bad link is the only line printed; before the vehicle is heard, so
    # no kernel compiles in flight (what arrives meanwhile waits in the socket)
    if spec.belief.kind == "probabilistic":
        logging.getLogger("etgoa.companion").info("belief %s", prior.describe())
    from mission_specs.model.chart import a_priori_map

    policies = spec_policies(view)
    warm(view, policies, a_priori_map(spec, 0))
    stopping = []  # the signal's name: a stop is a clean exit with a summary, whichever of the two
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda n, _f: stopping.append(signal.Signals(n).name))
    feed = []  # one feed for the process's life, opened when the first vehicle is known
    stop = lambda: bool(stopping)  # noqa: E731

    def episode(link):
        return _episode(args, link, spec, view, policies, feed_config, feed, stopping)

    try:
        if args.service:
            from companion.service import serve

            return serve(link, open_link, episode, stop, args.max_restarts)
        return episode(link)[0]
    except LinkError as e:
        print(f"etgoa companion: {e}", file=sys.stderr)
        return 1
    finally:
        for f in feed:
            f.close()
        link.close()


def _episode(args, link, spec, view, policies, feed_config, feed: list, stopping: list):
    """One episode against the vehicle on `link`: (exit code, (last step, boot ms) or None)."""
    from companion.live import Companion, CompanionSettings
    from companion.live.stopping import leave_vehicle

    stop = lambda: bool(stopping)  # noqa: E731
    if link.wait_autopilot(args.wait, stop=stop) is None:
        print("outcome: stopped before the vehicle appeared", flush=True)
        return 0, None
    from companion.world_check import WorldMismatch, check_world

    try:  # the same world on both sides (companion/world_check.py)
        world = check_world(link, spec, args.seed,
                            lambda text: print(f"etgoa companion: {text}", file=sys.stderr, flush=True))
    except WorldMismatch as e:
        print(f"etgoa companion: {e}", file=sys.stderr)
        return 2, None
    seed = world.seed
    authority = args.authority or (COMMAND if world.project_sitl else FOREIGN_AUTHORITY)
    may_arm = world.project_sitl if args.arm is None else args.arm
    log = logging.getLogger("etgoa.companion")
    log.info("authority %s (%s), arming %s%s", authority, "given" if args.authority else
             ("the project's SITL" if world.project_sitl else "a vehicle that is not the project's SITL"),
             "allowed" if may_arm else "left to the operator",
             ": it REPLACES the vehicle's mission with [home, goal]" if authority != "advise" else "")
    log.info("detections: --sensing %s; the rollouts drive by %s navigation", args.sensing, view.vehicle.navigation)
    vehicle_id = args.vehicle_id or f"sysid{link.vehicle.sysid}"
    if feed_config is not None and not feed:
        from companion.feed import Feed

        feed.append(Feed(feed_config, vehicle_id, prefix=args.prefix))
    from companion.sensing import make_sensing

    try:
        from mission_specs.model.chart import a_priori_map

        sensing = make_sensing(args.sensing, view, a_priori_map(spec, seed), args.sensing_map, feed_config,
                               vehicle_id, args.prefix, args.obstacle_dust)
    except (ValueError, OSError) as e:
        print(f"etgoa companion: {e}", file=sys.stderr)
        return 2, None
    settings = CompanionSettings.of(spec, vehicle_id, seed=seed, strategy=args.strategy, policies=policies,
                                    log_path=args.log, goal_by=args.goal_by, step_timeout=args.step_timeout,
                                    authority=authority, may_arm=may_arm, confidence_hz=args.confidence_rate)
    agent = Companion(settings, link, feed=feed[0] if feed else None, sensing=sensing)
    try:
        outcome = agent.run(timeout_s=args.wait, stop=stop)
        tail = ""
        if stopping:  # told to stop mid-episode: say so to the vehicle, and leave it as the policy says
            tail = f"; stopped by {stopping[0]}, vehicle {leave_vehicle(agent, args.on_stop, stopping[0])}"
        line = (f"outcome: {outcome}" + (f" at {agent.names[agent.goal]}" if agent.goal is not None else "")
                + f" after step {agent.last_step}, {len(agent.decisions)} assessment"
                + f"{'' if len(agent.decisions) == 1 else 's'}"
                + f"; not believed: {agent.malformed} malformed, {agent.implausible} implausible" + tail)
        print(line, flush=True)
        if args.service:
            log.warning("%s", line)  # into the rotated log file too, even with --quiet
        return 0, (agent.last_step, agent.ep.vehicle_ms or 0)
    finally:
        agent.close()
