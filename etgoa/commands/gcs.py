"""`etgoa gcs`: watch vehicles' confidence over zenoh (docs/feed.md).

Finds vehicles by their liveliness tokens (those already present are reported at start), asks
each new one's `status` queryable for its latest state, then folds the live feed into a
per-vehicle view: a refreshing table on a terminal, plain text lines otherwise, or with
`--json` one JSON object per message for piping. `--record FILE.jsonl` appends every message.
Stops cleanly on Ctrl-C, SIGTERM or after `--duration` seconds.

`GroundStation` is the zenoh side alone (subscribers, status queries, a queue of `Message`s)
so `etgoa run` can feed a `FleetView` from its own session.
"""
from __future__ import annotations

import argparse
import os
import queue
import shutil
import signal
import sys
import threading
import time
from typing import Callable, TextIO

import zenoh

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import add_zenoh_arguments, open_session, settings_from_args
from etgoa.feed_view import MAX_ID_LEN, MAX_VEHICLES, FleetView, Message, event_text


def _remember(table: dict, key, value, limit: int) -> None:
    """table[key] = value, forgetting the oldest entries beyond `limit` (hostile keys are endless)."""
    table.pop(key, None)
    table[key] = value
    while len(table) > limit:
        del table[next(iter(table))]


class GroundStation:
    """Subscribes to `<prefix>/<vehicle>/**` and to the vehicles' liveliness tokens.

    `get(timeout)` returns the next `Message` (or None). Vehicles are found both by querying
    the tokens present at start and by a liveliness subscriber (with history); a vehicle's
    appearance is reported once per transition, and when `get` returns it the vehicle has
    already been sent a `status` query, whose answer comes later as a `status` message (asked
    again, up to 3 times, if no queryable answered yet). A gap in a vehicle's event or
    assessment `seq` (messages dropped on congestion) also asks for status, whose last events
    fill the gap. Payloads that are not JSON objects (or that fail fs.decode's bounds), vehicle
    ids longer than MAX_ID_LEN, and payloads naming another vehicle than their key are
    skipped; `warn` is called once per key that carried one (`skipped` counts them, for at
    most TRACKED keys; the per-vehicle tables are bounded the same way).

    Call `close()` (or use it as a context manager) before the interpreter exits: zenoh runs
    the callbacks on non-daemon threads that live until the subscribers are undeclared.
    """

    TRACKED = 4 * MAX_VEHICLES  # vehicles / keys remembered for seq, liveliness and warnings
    STATUS_ATTEMPTS = 3
    STATUS_RETRY_S = 0.5
    GAP_QUERY_EVERY_S = 1.0

    def __init__(self, session: zenoh.Session, prefix: str = fs.DEFAULT_PREFIX, vehicle: str = "*",
                 *, status_timeout: float = 3.0, warn: Callable[[str], None] | None = None):
        self.session = session
        self.prefix = fs.check_prefix(prefix)
        self.vehicle = vehicle if vehicle == "*" else fs.check_chunk(vehicle)
        self.status_timeout = status_timeout
        self.warn = warn or (lambda text: print(text, file=sys.stderr, flush=True))
        self.skipped: dict[str, int] = {}
        self.gaps = 0  # event/assessment messages known lost (seq jumps)
        self._queue: queue.Queue[Message | tuple] = queue.Queue()
        self._entities: list = []
        self._lock = threading.Lock()
        self._alive: dict[str, bool] = {}
        self._seq: dict[tuple[str, str], int] = {}
        self._last_gap_query: dict[str, float] = {}
        self._retries: list[tuple[float, str, int]] = []  # (due, vehicle, attempt)

    def start(self) -> "GroundStation":
        base = f"{self.prefix}/{self.vehicle}"
        # the tokens already there: asked before the liveliness subscriber exists (with zenoh
        # 1.10, a client's liveliness get through a router can come back empty once that
        # client has a liveliness subscriber); the subscriber's history reports them too
        try:
            self.session.liveliness().get(f"{base}/{fs.ALIVE}", self._on_alive_reply, timeout=self.status_timeout)
        except Exception as exc:
            self.warn(f"etgoa gcs: liveliness query failed: {exc}")
        self._entities.append(self.session.declare_subscriber(f"{base}/**", self._on_sample))
        self._entities.append(self.session.liveliness().declare_subscriber(
            f"{base}/{fs.ALIVE}", self._on_alive, history=True))
        return self

    def get(self, timeout: float | None = None) -> Message | None:
        deadline = time.monotonic() + (timeout or 0.0)
        while True:
            self._due_retries()
            wait = deadline - time.monotonic()
            try:
                item = self._queue.get(timeout=min(wait, 0.1)) if wait > 0 else self._queue.get_nowait()
            except queue.Empty:
                if time.monotonic() >= deadline:
                    return None
                continue
            if isinstance(item, tuple):  # ("no status", vehicle, attempt) from a finished query
                _, vehicle, attempt = item
                if attempt < self.STATUS_ATTEMPTS and self._alive.get(vehicle):
                    self._retries.append((time.monotonic() + self.STATUS_RETRY_S, vehicle, attempt + 1))
                continue
            if item.channel == fs.ALIVE and item.alive:
                self.query_status(item.vehicle)
            elif item.channel in ("event", "assessment") and item.payload is not None:
                self._check_seq(item)
            return item

    def query_status(self, vehicle: str, attempt: int = 1) -> None:
        """Ask `vehicle`'s status queryable; the answer arrives as a `status` Message."""
        answered = []

        def on_reply(reply: zenoh.Reply) -> None:
            if self._on_reply(reply):
                answered.append(True)

        def on_done() -> None:
            if not answered:
                self._queue.put(("no status", vehicle, attempt))
        try:
            self.session.get(fs.key(self.prefix, vehicle, fs.STATUS), zenoh.handlers.Callback(on_reply, on_done),
                             timeout=self.status_timeout)
        except Exception as exc:
            self.warn(f"etgoa gcs: status query to {vehicle} failed: {exc}")

    def close(self) -> None:
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._entities = []

    def __enter__(self) -> "GroundStation":
        return self.start() if not self._entities else self

    def __exit__(self, *exc) -> None:
        self.close()

    def _due_retries(self) -> None:
        if not self._retries:
            return
        now = time.monotonic()
        due = [r for r in self._retries if r[0] <= now]
        self._retries = [r for r in self._retries if r[0] > now]
        for _, vehicle, attempt in due:
            self.query_status(vehicle, attempt)

    def _check_seq(self, message: Message) -> None:
        seq = message.payload.get("seq")
        if not isinstance(seq, int) or isinstance(seq, bool):
            return
        key = (message.vehicle, message.channel)
        last = self._seq.get(key)
        _remember(self._seq, key, seq, self.TRACKED)
        if last is None or seq <= last or seq == last + 1:
            return  # first seen, in order, or a restarted feed counting from 1 again
        self.gaps += seq - last - 1
        now = time.monotonic()
        if now - self._last_gap_query.get(message.vehicle, -1e9) >= self.GAP_QUERY_EVERY_S:
            _remember(self._last_gap_query, message.vehicle, now, self.TRACKED)
            self.query_status(message.vehicle)

    # ---- zenoh callbacks (zenoh's threads): decode, then queue ------------------------------

    def _split(self, key: str) -> tuple[str, str] | None:
        return fs.split_key(self.prefix, key)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        parts = self._split(key)
        if parts is None or sample.kind != zenoh.SampleKind.PUT:
            return
        self._accept(key, parts[0], parts[1].split("/", 1)[0], sample.payload.to_bytes())

    def _on_reply(self, reply: zenoh.Reply) -> bool:
        sample = reply.ok
        if sample is None:
            return False
        key = str(sample.key_expr)
        parts = self._split(key)
        return parts is not None and self._accept(key, parts[0], fs.STATUS, sample.payload.to_bytes())

    def _on_alive_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._alive_change(str(reply.ok.key_expr), True)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self._alive_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def _alive_change(self, key: str, alive: bool) -> None:
        parts = self._split(key)
        if parts is None or parts[1] != fs.ALIVE or len(parts[0]) > MAX_ID_LEN:
            return
        with self._lock:  # one message per transition (history and the query overlap)
            if self._alive.get(parts[0]) == alive:
                return
            _remember(self._alive, parts[0], alive, self.TRACKED)
            self._queue.put(Message(key, parts[0], fs.ALIVE, alive=alive))

    def _accept(self, key: str, vehicle: str, channel: str, data: bytes) -> bool:
        try:
            payload = fs.decode(data) if len(vehicle) <= MAX_ID_LEN else None
            why = "not a JSON object within bounds"
            if payload is not None and payload.get("vehicle", vehicle) != vehicle:
                payload, why = None, "naming another vehicle than its key"
        except Exception:  # zenoh's thread: nothing may escape, whatever arrived
            payload, why = None, "unreadable"
        if payload is None:
            count = self.skipped.get(key, 0)
            _remember(self.skipped, key, count + 1, self.TRACKED)
            if count == 0:
                self.warn(f"etgoa gcs: skipping a payload {why} on {key[:120]} "
                          f"({len(data)} bytes; further ones on this key are skipped silently)")
            return False
        self._queue.put(Message(key, vehicle, channel, payload))
        return True


class Output:
    """Where the messages and the view go: --json lines, a terminal table or plain lines, --record."""

    def __init__(self, stream: TextIO, *, as_json: bool, record: str | None, refresh: float | None,
                 describe: str = ""):
        self.stream = stream
        self.as_json = as_json
        self.tty = stream.isatty() and not as_json
        self.refresh = refresh if refresh is not None else (0.5 if self.tty else 2.0)
        self.describe = describe
        self.record = open(record, "a", encoding="utf-8") if record else None
        self._shown_version = -1
        self._next_draw = 0.0

    def message(self, message: Message) -> None:
        line = None
        if self.as_json or self.record:
            line = fs.encode(message.to_json())  # strict JSON: non-finite numbers become null
        if self.record:
            self.record.write(line + "\n")
            self.record.flush()
        if self.as_json:
            self.stream.write(line + "\n")
            self.stream.flush()
        elif not self.tty:
            text = _plain_line(message)
            if text:
                self.stream.write(text + "\n")
                self.stream.flush()

    def tick(self, view: FleetView, now: float, final: bool = False) -> None:
        """Draw the view if it changed, at most every `refresh` s; `final`: now, if anything is unshown
        (so the last state is drawn once, never twice)."""
        if self.as_json or view.version == self._shown_version:
            return
        if now < self._next_draw and not final:
            return
        self._next_draw, self._shown_version = now + self.refresh, view.version
        stamp = time.strftime("%H:%M:%S", time.localtime(now))
        if self.tty:
            width = _terminal_width()
            self.stream.write(f"\x1b[H\x1b[J etgoa gcs  {self.describe}  {stamp}\n{view.table(width)}\n")
        else:
            self.stream.write("".join(f"{stamp} | {line}\n" for line in view.lines()))
        self.stream.flush()

    def close(self) -> None:
        if self.record:
            self.record.close()


def _plain_line(message: Message) -> str | None:
    """The lines a log (non-terminal, non-JSON) gets at once: vehicles coming and going, events."""
    stamp = time.strftime("%H:%M:%S", time.localtime(message.received))
    if message.channel == fs.ALIVE:
        return f"{stamp} {message.vehicle} {'appeared' if message.alive else 'gone (liveliness token withdrawn or lost)'}"
    if message.channel == "event" and message.payload is not None:
        return f"{stamp} {message.vehicle} event {event_text(message.payload)}"
    return None


def _terminal_width() -> int:
    """The terminal's columns now (it may have been resized), at least 40."""
    return max(40, shutil.get_terminal_size((120, 24)).columns)


def configure(parser: argparse.ArgumentParser) -> None:
    add_zenoh_arguments(parser)
    parser.add_argument("--vehicle", default="*", metavar="ID|*", help="watch one vehicle (default: all)")
    parser.add_argument("--prefix", default=fs.DEFAULT_PREFIX, help="root key prefix (default: etgoa)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per message instead of the view")
    parser.add_argument("--record", metavar="FILE.jsonl", help="append every message to this JSONL file")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--refresh", type=float, metavar="S",
                        help="redraw the view at most every S seconds (default 0.5 on a terminal, 2 otherwise)")
    parser.add_argument("--events", type=int, default=3, metavar="N", help="events shown per vehicle (default 3)")
    parser.add_argument("--si-threshold", type=_thresholds, metavar="D|NAME=D,...",
                        help="the SI threshold to show for vehicles whose feed does not announce one "
                             "(e.g. 0.05, or craters=0.05,dust=0.05)")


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


def feed_target(args: argparse.Namespace):
    """(zenoh settings, config, key prefix, vehicle id or "*") from a ground station's flags; ValueError if bad."""
    settings = settings_from_args(args, role="gcs")
    config = settings.config()
    prefix = fs.check_prefix(args.prefix)
    vehicle = args.vehicle if args.vehicle == "*" else fs.check_chunk(args.vehicle)
    return settings, config, prefix, vehicle


def messages(station, stop: threading.Event, deadline: float | None):
    """The station's messages until `stop` is set or the monotonic `deadline` passes."""
    while not stop.is_set():
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
            return
        message = station.get(timeout=min(0.1, left) if left is not None else 0.1)
        if message is not None:
            yield message


def main(args: argparse.Namespace) -> int:
    try:
        settings, config, prefix, vehicle = feed_target(args)
    except ValueError as exc:
        print(f"etgoa gcs: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    restore = _install_signal_handlers(stop)
    deadline = time.monotonic() + args.duration if args.duration is not None else None
    session = station = output = None
    try:
        session = _open(config, settings.describe(), stop, deadline)
        if session is None:
            return 0 if stop.is_set() else 1
        output = Output(sys.stdout, as_json=args.json, record=args.record, refresh=args.refresh,
                        describe=f"zenoh {settings.describe()}  keys {prefix}/{vehicle}/")
        station = GroundStation(session, prefix, vehicle).start()
        view = FleetView(events_shown=args.events, si_threshold=args.si_threshold)
        for message in messages(station, stop, deadline):
            view.fold(message)
            output.message(message)
            output.tick(view, time.time())
        if not args.json:
            output.tick(view, time.time(), final=True)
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


def _open(config: zenoh.Config, describe: str, stop: threading.Event, deadline: float | None):
    """Open the session, waiting (retrying every second) while its router is not up yet."""
    told = False
    while True:
        try:
            return open_session(config)
        except RuntimeError as exc:
            if not told:
                print(f"etgoa gcs: {exc}; waiting for it ({describe})", file=sys.stderr, flush=True)
                told = True
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
            return None
        if stop.wait(1.0 if left is None else min(1.0, left)):
            return None


def _install_signal_handlers(stop: threading.Event) -> Callable[[], None]:
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        previous[signum] = signal.signal(signum, lambda *_: stop.set())

    def restore() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return restore


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass
