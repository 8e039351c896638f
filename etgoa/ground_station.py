"""A ground station's zenoh side: the confidence feed received as a queue of `Message`s.

Shared by every tool that watches the feed (`etgoa gcs`, `etgoa dashboard`, your own): what
each does with the messages differs, but finding vehicles, asking late joiners for their
status, repairing seq gaps and refusing hostile payloads must not (docs/feed.md).

    settings, config, prefix, vehicle = feed_target(args)   # from add_zenoh_arguments' flags
    stop = threading.Event()
    restore = install_signal_handlers(stop)                  # Ctrl-C / SIGTERM set `stop`
    session = connect(config, settings.describe(), stop, deadline)
    with GroundStation(session, prefix, vehicle) as station:
        for message in messages(station, stop, deadline):
            ...
    session.close(); restore()

Pure of any output but the warnings on stderr: rendering is the caller's.
"""
from __future__ import annotations

import argparse
import queue
import signal
import sys
import threading
import time
from typing import Callable, Iterator

import zenoh

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import open_session, settings_from_args
from etgoa.feed_order import Missed
from etgoa.feed_view import MAX_ID_LEN, MAX_VEHICLES, Message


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
    fill the gap. Every live channel's seq is followed: `missed` counts, per vehicle, the
    messages that never reached `get` (lost in zenoh, or dropped by the full queue below), and
    each Message carries its vehicle's count so far as `missed`. Payloads that are not JSON objects (or that fail fs.decode's bounds), vehicle
    ids longer than MAX_ID_LEN, and payloads naming another vehicle than their key are
    skipped; `warn` is called once per key that carried one (`skipped` counts them, for at
    most TRACKED keys; the per-vehicle tables are bounded the same way).

    The queue between zenoh's threads and `get` is bounded (MAX_QUEUED messages, MAX_QUEUED_BYTES
    of payload): a flood faster than the consumer folds is dropped on arrival, counted in
    `dropped` and warned about once, rather than growing memory until the process dies; a
    vehicle's next telemetry, or its status (asked again on the seq gap), repairs the view.

    Call `close()` (or use it as a context manager) before the interpreter exits: zenoh runs
    the callbacks on non-daemon threads that live until the subscribers are undeclared.
    """

    TRACKED = 4 * MAX_VEHICLES  # vehicles / keys remembered for seq, liveliness and warnings
    STATUS_ATTEMPTS = 3
    STATUS_RETRY_S = 0.5
    GAP_QUERY_EVERY_S = 1.0
    MAX_QUEUED = 4096  # messages waiting for `get`: seconds of a busy fleet
    MAX_QUEUED_BYTES = 16 * 1024 * 1024  # of their payloads (a decoded one is several times larger)

    def __init__(self, session: zenoh.Session, prefix: str = fs.DEFAULT_PREFIX, vehicle: str = "*",
                 *, status_timeout: float = 3.0, warn: Callable[[str], None] | None = None):
        self.session = session
        self.prefix = fs.check_prefix(prefix)
        self.vehicle = vehicle if vehicle == "*" else fs.check_chunk(vehicle)
        self.status_timeout = status_timeout
        self.warn = warn or (lambda text: print(text, file=sys.stderr, flush=True))
        self.skipped: dict[str, int] = {}
        self.gaps = 0  # event/assessment messages known lost (seq jumps)
        self._queue: queue.Queue[tuple[int, Message | tuple]] = queue.Queue(self.MAX_QUEUED)
        self._queued_bytes = 0
        self.dropped = 0  # messages refused because the queue was full
        self._entities: list = []
        self._lock = threading.Lock()
        self._alive: dict[str, bool] = {}
        self.missed = Missed(self.TRACKED)  # per vehicle, from every live channel's seq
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
                size, item = self._queue.get(timeout=min(wait, 0.1)) if wait > 0 else self._queue.get_nowait()
            except queue.Empty:
                if time.monotonic() >= deadline:
                    return None
                continue
            with self._lock:
                self._queued_bytes -= size
            if isinstance(item, tuple):  # ("no status", vehicle, attempt) from a finished query
                _, vehicle, attempt = item
                if attempt < self.STATUS_ATTEMPTS and self._alive.get(vehicle):
                    self._retries.append((time.monotonic() + self.STATUS_RETRY_S, vehicle, attempt + 1))
                continue
            if item.channel == fs.ALIVE and item.alive:
                self.query_status(item.vehicle)
            elif item.channel not in (fs.STATUS, fs.ALIVE) and item.payload is not None:
                self._check_seq(item)
            item.missed = self.missed.of(item.vehicle)
            return item

    def query_status(self, vehicle: str, attempt: int = 1) -> None:
        """Ask `vehicle`'s status queryable; the answer arrives as a `status` Message."""
        answered = []

        def on_reply(reply: zenoh.Reply) -> None:
            if self._on_reply(reply):
                answered.append(True)

        def on_done() -> None:
            if not answered:
                self._offer(("no status", vehicle, attempt))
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
        gap = self.missed.see(message.vehicle, message.channel, message.payload.get("seq"))
        if not gap or message.channel not in ("event", "assessment"):
            return  # missed telemetry or maps are replaced by the next ones; status would not bring them
        self.gaps += gap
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
        self._offer(Message(key, parts[0], fs.ALIVE, alive=alive))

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
        return self._offer(Message(key, vehicle, channel, payload), len(data))

    def _offer(self, item, size: int = 0) -> bool:
        """Queue `item` unless the queue is full (zenoh's thread must never block); counted."""
        with self._lock:
            full = self._queued_bytes + size > self.MAX_QUEUED_BYTES
            if not full:
                try:
                    self._queue.put_nowait((size, item))
                    self._queued_bytes += size
                except queue.Full:
                    full = True
            if full:
                self.dropped += 1
                first = self.dropped == 1
        if full and first:
            self.warn(f"etgoa gcs: messages arrive faster than they are shown; dropping what does not fit "
                      f"in the queue ({self.MAX_QUEUED} messages, {self.MAX_QUEUED_BYTES // 2**20} MiB), "
                      "counted as dropped")
        return not full


def feed_target(args: argparse.Namespace):
    """(zenoh settings, config, key prefix, vehicle id or "*") from a ground station's flags
    (`add_zenoh_arguments` plus `--prefix` and `--vehicle`); ValueError if bad."""
    settings = settings_from_args(args, role="gcs")
    config = settings.config()
    prefix = fs.check_prefix(args.prefix)
    vehicle = args.vehicle if args.vehicle == "*" else fs.check_chunk(args.vehicle)
    return settings, config, prefix, vehicle


def connect(config: zenoh.Config, describe: str, stop: threading.Event,
            deadline: float | None) -> zenoh.Session | None:
    """Open the session, waiting (retrying every second) while its router is not up yet: a
    ground station is often started before the vehicles' router. None when `stop` is set or the
    monotonic `deadline` passes first."""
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


def install_signal_handlers(stop: threading.Event) -> Callable[[], None]:
    """Make SIGINT and SIGTERM set `stop` (so the sessions close before exit, see GroundStation);
    returns what puts the previous handlers back. Off the main thread (where signals cannot be
    handled) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        previous[signum] = signal.signal(signum, lambda *_: stop.set())

    def restore() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return restore


def messages(station: GroundStation, stop: threading.Event, deadline: float | None) -> Iterator[Message]:
    """The station's messages until `stop` is set or the monotonic `deadline` passes."""
    while not stop.is_set():
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
            return
        message = station.get(timeout=min(0.1, left) if left is not None else 0.1)
        if message is not None:
            yield message
