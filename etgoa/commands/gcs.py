"""`etgoa gcs`: watch vehicles' confidence over zenoh (docs/feed.md).

Finds vehicles by their liveliness tokens (those already present are reported at start), asks
each new one's `status` queryable for its latest state, then folds the live feed into a
per-vehicle view: a refreshing table on a terminal, plain text lines otherwise, or with
`--json` one JSON object per message for piping. `--record FILE.jsonl` appends every message,
rotated past `--record-max-mb` (a flood must not fill the disk).
Stops cleanly on Ctrl-C, SIGTERM or after `--duration` seconds.

The zenoh side is `etgoa.ground_station`, the view `etgoa.feed_view`, the writing
`etgoa.gcs_output`: this module only wires them to the flags.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import add_zenoh_arguments
from etgoa.feed_view import FleetView
from etgoa.gcs_output import Output
from etgoa.ground_station import GroundStation, connect, feed_target, install_signal_handlers, messages


def configure(parser: argparse.ArgumentParser) -> None:
    add_zenoh_arguments(parser)
    parser.add_argument("--vehicle", default="*", metavar="ID|*", help="watch one vehicle (default: all)")
    parser.add_argument("--prefix", default=fs.DEFAULT_PREFIX, help="root key prefix (default: etgoa)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per message instead of the view")
    parser.add_argument("--record", metavar="FILE.jsonl", help="append every message to this JSONL file")
    parser.add_argument("--record-max-mb", type=_positive, default=100.0, metavar="MB",
                        help="rotate the record past this size: FILE -> FILE.1 -> FILE.2 (default 100)")
    parser.add_argument("--record-keep", type=int, default=2, metavar="N",
                        help="rotated records kept besides FILE (default 2; the oldest is deleted)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--refresh", type=float, metavar="S",
                        help="redraw the view at most every S seconds (default 0.5 on a terminal, 2 otherwise)")
    parser.add_argument("--events", type=int, default=3, metavar="N", help="events shown per vehicle (default 3)")
    parser.add_argument("--si-threshold", type=_thresholds, metavar="D|NAME=D,...",
                        help="the SI threshold to show for vehicles whose feed does not announce one "
                             "(e.g. 0.05, or craters=0.05,dust=0.05)")


def _positive(text: str) -> float:
    try:
        number = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not number > 0 or number == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive size in MB, got {text}")
    return number


def _thresholds(text: str) -> dict:
    """`0.05` or `craters=0.05,dust=0.05` -> {name: delta}, each in [0, 1]."""
    out = {}
    for part in text.split(","):
        name, _, value = part.rpartition("=")
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
        if not 0.0 <= number <= 1.0:
            raise argparse.ArgumentTypeError(f"must be in [0, 1], got {value}")
        out[name.strip() or "all"] = number
    return out


def main(args: argparse.Namespace) -> int:
    try:
        settings, config, prefix, vehicle = feed_target(args)
    except ValueError as exc:
        print(f"etgoa gcs: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    restore = install_signal_handlers(stop)
    deadline = time.monotonic() + args.duration if args.duration is not None else None
    session = station = output = None
    try:
        session = connect(config, settings.describe(), stop, deadline)
        if session is None:
            return 0 if stop.is_set() else 1
        output = Output(sys.stdout, as_json=args.json, record=args.record, refresh=args.refresh,
                        describe=f"zenoh {settings.describe()}  keys {prefix}/{vehicle}/",
                        record_max_bytes=int(args.record_max_mb * 2**20), record_keep=max(0, args.record_keep))
        station = GroundStation(session, prefix, vehicle).start()
        view = FleetView(events_shown=args.events, si_threshold=args.si_threshold)
        for message in messages(station, stop, deadline):
            view.fold(message)
            output.message(message)
            output.tick(view, time.time())
        if not args.json:  # (--json readers count gaps from the seq they are given)
            output.tick(view, time.time(), final=True)
            print(f"etgoa gcs: {view.missed_line()}", flush=True)
        return 0
    except BrokenPipeError:  # `etgoa gcs --json | head`: the reader left
        _silence_stdout()
        return 0
    except OSError as exc:
        print(f"etgoa gcs: {exc}", file=sys.stderr)
        return 1
    finally:
        if station is not None:
            station.close()
        if session is not None:
            session.close()  # before the interpreter exits (zenoh threads must not outlive it)
        if output is not None:
            output.close()
        restore()


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's last flush does not hit the closed pipe again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass
