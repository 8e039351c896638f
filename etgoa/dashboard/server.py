"""The dashboard's HTTP side: the page, its assets, a JSON snapshot and a server-sent-events stream.

    GET /              index.html            GET /static/<file>   the page's CSS and JS
    GET /api/fleet     every vehicle's state and overview line (JSON; ?detail= as below)
    GET /events        text/event-stream: "fleet" (the snapshot) once, then per change a
                       "summary" event (the vehicle's overview line, a few hundred bytes) and,
                       for a vehicle the page details, a "vehicle" event (its whole state);
                       ": ping" every 15 s
    ?detail=rover3     whole states of these vehicles only (comma-separated, at most MAX_DETAIL);
                       `*` (or no detail) every vehicle's; `auto` every vehicle's while the fleet
                       has at most AUTO_ALL, none beyond (the page then picks one)

Standard library only (`http.server.ThreadingHTTPServer`, one thread per connection; see
docs/dashboard.md for why). `Hub.publish(state)` encodes a change once and hands the bytes to
every stream's own bounded queue, so a slow browser never holds up the feed or the others:
one that falls QUEUE events or QUEUE_BYTES behind is dropped (its connection closed) and its
EventSource reconnects (and gets a fresh snapshot).

The page has no login, so the server defends itself: at most MAX_CONNECTIONS sockets at once
(more get 503 and are closed unanswered by a thread), a socket that sends nothing or stops
reading for IDLE_S is closed, at most MAX_STREAMS event streams, and a request whose Host is
not an IP address, localhost or a name it was told is refused with 421: a DNS-rebinding page
(evil.example resolving to 127.0.0.1) would otherwise read /api/fleet from the victim's browser.
"""
from __future__ import annotations

import ipaddress
import mimetypes
import queue
import threading
import urllib.parse
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Callable

from etgoa_msgs import feed_schema as fs

STATIC = Path(__file__).with_name("static")
QUEUE = 256  # SSE events buffered per browser before it is dropped
QUEUE_BYTES = 8 * 1024 * 1024  # and bytes: one state can be a few hundred kB
MAX_EVENT_BYTES = 1024 * 1024  # one vehicle's state; fleet.py's bounds keep it well under
PING_S = 15.0
IDLE_S = 10.0  # a socket silent (or not reading) this long is closed
MAX_CONNECTIONS = 128  # sockets served at once; each costs a thread
MAX_STREAMS = 32  # of which event streams (each is sent every change)
MAX_DETAIL = 8  # vehicles one page may ask whole states of
AUTO_ALL = 4  # `detail=auto`: whole states of every vehicle up to this fleet size


def sse(event: str, data: object) -> bytes:
    """One server-sent event; the JSON is one line, so one `data:` field carries it."""
    text = fs.encode(data)  # strict JSON that never raises (NaN and infinities as null)
    return f"event: {event}\ndata: {text}\n\n".encode()


def parse_detail(query: str) -> frozenset | str | None:
    """The `detail` of a query string: None (every vehicle), "auto", or a set of vehicle ids."""
    from urllib.parse import parse_qs

    values = parse_qs(query, keep_blank_values=True).get("detail")
    if not values or values[-1] in ("", "*"):
        return None if not values or values[-1] == "*" else frozenset()
    if values[-1] == "auto":
        return "auto"
    names = [n for n in values[-1].split(",") if n and len(n) <= 64]
    return frozenset(names[:MAX_DETAIL])


class Stream:
    """One page's bounded queue of encoded events; `dropped` once it fell behind. `detail`: the
    vehicles whose whole state it is sent (None: all; "auto": all while `count()` <= AUTO_ALL)."""

    def __init__(self, detail: frozenset | str | None = None, count: Callable[[], int] = lambda: 0):
        self.detail, self._count = detail, count
        self.queue: queue.Queue = queue.Queue(QUEUE)
        self.bytes = 0
        self.dropped = threading.Event()
        self._lock = threading.Lock()

    def wants(self, vehicle: str) -> bool:
        if self.detail is None:
            return True
        if self.detail == "auto":
            return self._count() <= AUTO_ALL
        return vehicle in self.detail

    def put(self, data: bytes) -> bool:
        with self._lock:
            if self.dropped.is_set() or self.bytes + len(data) > QUEUE_BYTES:
                return False
            try:
                self.queue.put_nowait(data)
            except queue.Full:
                return False
            self.bytes += len(data)
            return True

    def get(self, timeout: float) -> bytes | None:
        """The next event, b"" when none came within `timeout`, None when the stream is to end."""
        if self.dropped.is_set():
            return None
        try:
            data = self.queue.get(timeout=timeout)
        except queue.Empty:
            return b""
        if data is None:
            return None
        with self._lock:
            self.bytes -= len(data)
        return data

    def end(self) -> None:
        """Wake the reader and make it close: emptied first, or the marker would not fit."""
        with self._lock:
            self.dropped.set()
            while True:
                try:
                    self.queue.get_nowait()
                except queue.Empty:
                    break
            self.bytes = 0
            self.queue.put_nowait(None)


class Hub:
    """Fans encoded events out to the open streams; `count()` is the fleet's size (for `auto`)."""

    def __init__(self, count: Callable[[], int] = lambda: 0):
        self.count = count
        self._lock = threading.Lock()
        self._streams: set[Stream] = set()
        self.closed = threading.Event()
        self.sent = 0
        self.dropped_streams = 0
        self.refused_streams = 0
        self.oversize = 0  # states not sent: over MAX_EVENT_BYTES
        self.sent_bytes = 0

    def open(self, detail: frozenset | str | None = None) -> Stream | None:
        """A new stream, or None when MAX_STREAMS are open."""
        with self._lock:
            if len(self._streams) >= MAX_STREAMS:
                self.refused_streams += 1
                return None
            stream = Stream(detail, self.count)
            self._streams.add(stream)
        return stream

    def close_stream(self, stream: Stream) -> None:
        with self._lock:
            self._streams.discard(stream)

    def publish(self, state: dict) -> None:
        """Send a vehicle's whole state to the streams that detail it."""
        whole = sse("vehicle", state)
        if len(whole) > MAX_EVENT_BYTES:
            self.oversize += 1
            return
        self._fan(state.get("vehicle"), b"", lambda: whole)

    def change(self, vehicle, line: Callable[[], dict] | None, state: Callable[[], dict]) -> None:
        """One vehicle changed: its overview `line()` (None when the line did not change) to every
        stream, its whole `state()` to those that detail it; each encoded once, and only if sent."""
        def whole() -> bytes:
            data = sse("vehicle", state())
            if len(data) > MAX_EVENT_BYTES:
                self.oversize += 1
                return b""
            return data
        self._fan(vehicle, None if line is None else (lambda: sse("summary", line())), whole)

    def _fan(self, vehicle, summary, whole: Callable[[], bytes]) -> None:
        with self._lock:
            streams = list(self._streams)
        if not streams:
            return
        line = summary() if callable(summary) else (summary or b"")
        encoded = None
        for stream in streams:
            data = line
            if stream.wants(vehicle):
                if encoded is None:
                    encoded = whole()
                data = line + encoded
            if not data:
                continue
            if stream.put(data):
                self.sent += 1
                self.sent_bytes += len(data)
            else:  # a browser that stopped reading: close it, its EventSource reconnects
                self.close_stream(stream)
                self.dropped_streams += 1
                stream.end()

    @property
    def streams(self) -> int:
        with self._lock:
            return len(self._streams)

    def close_streams(self) -> None:
        """End every stream as if each fell behind (their pages reconnect); the hub stays open."""
        with self._lock:
            streams, self._streams = list(self._streams), set()
        for stream in streams:
            stream.end()

    def close(self) -> None:
        self.closed.set()
        with self._lock:
            streams, self._streams = list(self._streams), set()
        for stream in streams:
            stream.end()


def host_allowed(header: str | None, names: frozenset = frozenset()) -> bool:
    """True for a Host naming an IP address, localhost or one of `names` (any port): a name
    that could be rebound to us by someone else's DNS is refused."""
    if not header:
        return False
    host = header.strip().lower()
    if host.startswith("["):
        host = host[1:].split("]", 1)[0]
    elif host.count(":") == 1:
        host = host.split(":", 1)[0]
    if host in ("localhost", *names):
        return True
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


# a GET route beside the fixed ones: query parameters -> (status, body, content type)
Route = Callable[[dict], "tuple[HTTPStatus, bytes, str]"]


def make_handler(hub: Hub, snapshot: Callable[..., list], describe: Callable[[], dict],
                 hosts: frozenset = frozenset(), summaries: Callable[[], list] = lambda: [],
                 routes: dict[str, Route] | None = None):
    """`snapshot(wants)`: the whole states of the vehicles `wants(name)` (every one when None); a
    `snapshot()` of no argument (every state) is filtered here. `routes`: more GET paths (the replay's)."""
    import inspect

    routes = dict(routes or {})

    if not inspect.signature(snapshot).parameters:
        every = snapshot

        def snapshot(wants=None):
            return [st for st in every() if wants is None or wants(st.get("vehicle"))]

    class Handler(BaseHTTPRequestHandler):
        server_version = "etgoa-dashboard"
        protocol_version = "HTTP/1.1"
        timeout = IDLE_S  # socket timeout: reading a request line, and every write to a page

        def log_message(self, format: str, *args) -> None:  # quiet: no line per request
            pass

        def do_GET(self) -> None:
            path, _, query = self.path.partition("?")
            if not host_allowed(self.headers.get("Host"), hosts):
                self.server.refused_hosts += 1
                self.close_connection = True
                self._send(HTTPStatus.MISDIRECTED_REQUEST, b"host not served here\n", "text/plain")
                return
            if path in ("/", "/index.html"):
                self._file(STATIC / "index.html")
            elif path.startswith("/static/"):
                name = path[len("/static/"):]
                target = (STATIC / name).resolve()
                if "/" in name or ".." in name or not target.is_file() or target.parent != STATIC.resolve():
                    self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")
                else:
                    self._file(target)
            elif path == "/api/fleet":
                wants = Stream(parse_detail(query), hub.count).wants
                body = fs.encode({"about": describe(), "vehicles": snapshot(wants), "summaries": summaries()})
                self._send(HTTPStatus.OK, body.encode(), "application/json")
            elif path == "/events":
                self._events(parse_detail(query))
            elif path in routes:  # e.g. /api/replay (replay.py)
                try:
                    fields = urllib.parse.parse_qs(query, max_num_fields=16)
                except ValueError:
                    self._send(HTTPStatus.BAD_REQUEST, b"too many query fields\n", "text/plain")
                    return
                self._send(*routes[path]({k: v[-1] for k, v in fields.items()}))
            else:
                self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

        def _file(self, target: Path) -> None:
            kind = mimetypes.guess_type(target.name)[0] or "application/octet-stream"
            self._send(HTTPStatus.OK, target.read_bytes(), kind + ("; charset=utf-8" if kind.startswith("text") or
                                                                    kind.endswith("javascript") else ""))

        def _send(self, status: HTTPStatus, body: bytes, kind: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _events(self, detail) -> None:
            q = hub.open(detail)  # before the snapshot: no change falls between the two
            if q is None:
                self.close_connection = True
                self._send(HTTPStatus.SERVICE_UNAVAILABLE, b"too many pages open\n", "text/plain")
                return
            try:
                self.send_response(HTTPStatus.OK)
                self.send_header("Content-Type", "text/event-stream")
                self.send_header("Cache-Control", "no-store")
                self.send_header("X-Accel-Buffering", "no")
                self.end_headers()
                self.wfile.write(b"retry: 1000\n\n" + sse("fleet", {"about": describe(), "vehicles": snapshot(q.wants),
                                                                    "summaries": summaries()}))
                self.wfile.flush()
                while not hub.closed.is_set():
                    data = q.get(PING_S)
                    if data is None:
                        break
                    if not data:
                        data = b": ping\n\n"  # keeps proxies and dead-peer detection honest
                    self.wfile.write(data)
                    self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, OSError):
                pass  # the browser went away
            finally:
                hub.close_stream(q)
                self.close_connection = True

    return Handler


class DashboardServer(ThreadingHTTPServer):
    daemon_threads = True  # streams end with the process
    allow_reuse_address = True
    request_queue_size = 64

    def __init__(self, *args, max_connections: int = MAX_CONNECTIONS, **kwargs):
        self.max_connections = max_connections
        self.active = 0
        self.refused_connections = 0
        self.refused_hosts = 0
        self._count = threading.Lock()
        super().__init__(*args, **kwargs)

    def process_request(self, request, client_address) -> None:
        with self._count:
            full = self.active >= self.max_connections
            if not full:
                self.active += 1
        if full:  # answered here, on the accepting thread, without a thread of its own
            self.refused_connections += 1
            try:
                request.settimeout(0.5)
                request.sendall(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\n"
                                b"Connection: close\r\n\r\n")
            except OSError:
                pass
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except Exception:
            self._release()
            raise

    def process_request_thread(self, request, client_address) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._release()

    def _release(self) -> None:
        with self._count:
            self.active -= 1


def serve(host: str, port: int, hub: Hub, snapshot: Callable[..., list],
          describe: Callable[[], dict], hosts: frozenset = frozenset(),
          summaries: Callable[[], list] = lambda: [], routes: dict[str, Route] | None = None) -> DashboardServer:
    """Bind (OSError when the port is taken) and serve on a background thread; `shutdown()` stops it.
    `hosts`: names besides IP addresses and localhost that a request's Host may give; `routes`:
    more GET paths (the replay's)."""
    server = DashboardServer((host, port), make_handler(hub, snapshot, describe, frozenset(hosts), summaries,
                                                        routes))
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, name="dashboard-http",
                     daemon=True).start()
    return server
