"""`etgoa` command line: one subcommand per module, imported only when used.

Each subcommand module provides `configure(parser)` and `main(args) -> int`.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

os.environ.setdefault("MAVLINK20", "1")  # before any pymavlink import: we speak MAVLink 2

COMMANDS = {
    "validate": ("etgoa.commands.validate", "check mission-spec files"),
    "experiment": ("etgoa.commands.experiment", "run the paper's experiments in-process (or over MAVLink)"),
    "sitl": ("sitl_sim.cli", "run the SITL grid rover (a MAVLink 2 autopilot)"),
    "companion": ("companion.cli", "run the onboard ET-GOA companion against a vehicle"),
    "gcs": ("etgoa.commands.gcs", "watch vehicles' confidence over zenoh"),
    "dashboard": ("etgoa.commands.dashboard", "a live web page of the vehicles on the zenoh feed"),
    "foxglove": ("etgoa.commands.foxglove_bridge", "serve the zenoh feed of every vehicle to Foxglove over WebSocket"),
    "run": ("etgoa.commands.run", "the main job: SITL + companion + gcs view on loopback"),
    "fleet": ("etgoa.commands.fleet", "N rovers (SITL + companion each) behind one zenoh router, with dashboard and gcs"),
    "episode": ("etgoa.commands.episode", "run one in-process episode with a live text view"),
    "tlog": ("etgoa.commands.tlog", "print a telemetry log (.tlog) decoded with the etgoa dialect"),
    "replay": ("etgoa.commands.replay", "re-run the ET-GOA core over a recorded run; show where decisions differ"),
    "prior": ("etgoa.commands.prior", "fit the belief's priors on a population's training missions"),
    "plot": ("etgoa.commands.plot", "a recorded run's confidence timeline and map, to PNG and SVG"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="etgoa", description="Event-Triggered Generalized Outcome Assessment")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, helptext) in COMMANDS.items():
        sub.add_parser(name, help=helptext, add_help=False)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"etgoa: error: unknown command {argv[0]!r}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    try:
        module = importlib.import_module(COMMANDS[argv[0]][0])
        cmd_parser = argparse.ArgumentParser(prog=f"etgoa {argv[0]}", description=COMMANDS[argv[0]][1])
        module.configure(cmd_parser)
        # a command with a config file parses for itself (companion/config_file.py)
        args = module.parse(cmd_parser, argv[1:]) if hasattr(module, "parse") else cmd_parser.parse_args(argv[1:])
        return int(module.main(args) or 0)
    except KeyboardInterrupt:
        return 130
    except ModuleNotFoundError as e:  # the onboard install leaves the lab's packages out (pyproject.toml)
        extra = LAB_ONLY.get((e.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"etgoa {argv[0]}: needs {e.name}, which the '{extra}' extra installs: pip install 'etgoa[{extra}]'",
              file=sys.stderr)
        return 2


# packages only the experiments, figures and browser tests use: the extra that brings each
LAB_ONLY = {"scipy": "lab", "matplotlib": "lab", "selenium": "test"}


if __name__ == "__main__":
    sys.exit(main())
