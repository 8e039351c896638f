"""The dashboard's HTTP side: the page, its assets, a JSON snapshot and a server-sent-events stream.

    GET /              index.html            GET /static/<file>   the page's CSS and JS
    GET /api/fleet     every vehicle's state (JSON, what a page starts from)
    GET /events        text/event-stream: "fleet" (the snapshot) once, then one "vehicle"
                       event per change (that vehicle's whole state), ": ping" every 15 s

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


def sse(event: str, data: object) -> bytes:
    """One server-sent event; the JSON is one line, so one `data:` field carries it."""
    text = fs.encode(data)  # strict JSON that never raises (NaN and infinities as null)
    return f"event: {event}\ndata: {text}\n\n".encode()


class Stream:
    """One page's bounded queue of encoded events; `dropped` once it fell behind."""

    def __init__(self):
        self.queue: queue.Queue = queue.Queue(QUEUE)
        self.bytes = 0
        self.dropped = threading.Event()
        self._lock = threading.Lock()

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
    """Fans encoded events out to the open streams."""

    def __init__(self):
        self._lock = threading.Lock()
        self._streams: set[Stream] = set()
        self.closed = threading.Event()
        self.sent = 0
        self.dropped_streams = 0
        self.refused_streams = 0
        self.oversize = 0  # states not sent: over MAX_EVENT_BYTES

    def open(self) -> Stream | None:
        """A new stream, or None when MAX_STREAMS are open."""
        with self._lock:
            if len(self._streams) >= MAX_STREAMS:
                self.refused_streams += 1
                return None
            stream = Stream()
            self._streams.add(stream)
        return stream

    def close_stream(self, stream: Stream) -> None:
        with self._lock:
            self._streams.discard(stream)

    def publish(self, state: dict) -> None:
        data = sse("vehicle", state)
        if len(data) > MAX_EVENT_BYTES:
            self.oversize += 1
            return
        with self._lock:
            streams = list(self._streams)
        for stream in streams:
            if stream.put(data):
                self.sent += 1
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


def make_handler(hub: Hub, snapshot: Callable[[], list], describe: Callable[[], dict],
                 hosts: frozenset = frozenset(), routes: dict[str, Route] | None = None):
    routes = dict(routes or {})

    class Handler(BaseHTTPRequestHandler):
        server_version = "etgoa-dashboard"
        protocol_version = "HTTP/1.1"
        timeout = IDLE_S  # socket timeout: reading a request line, and every write to a page

        def log_message(self, format: str, *args) -> None:  # quiet: no line per request
            pass

        def do_GET(self) -> None:
            path = self.path.split("?", 1)[0]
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
                body = fs.encode({"about": describe(), "vehicles": snapshot()})
                self._send(HTTPStatus.OK, body.encode(), "application/json")
            elif path == "/events":
                self._events()
            elif path in routes:  # e.g. /api/replay (replay.py)
                try:
                    query = urllib.parse.parse_qs(self.path.partition("?")[2], max_num_fields=16)
                except ValueError:
                    self._send(HTTPStatus.BAD_REQUEST, b"too many query fields\n", "text/plain")
                    return
                self._send(*routes[path]({k: v[-1] for k, v in query.items()}))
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

        def _events(self) -> None:
            q = hub.open()  # before the snapshot: no change falls between the two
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
                self.wfile.write(b"retry: 1000\n\n" + sse("fleet", {"about": describe(), "vehicles": snapshot()}))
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


def serve(host: str, port: int, hub: Hub, snapshot: Callable[[], list],
          describe: Callable[[], dict], hosts: frozenset = frozenset(),
          routes: dict[str, Route] | None = None) -> DashboardServer:
    """Bind (OSError when the port is taken) and serve on a background thread; `shutdown()` stops it.
    `hosts`: names besides IP addresses and localhost that a request's Host may give; `routes`:
    more GET paths (the replay's)."""
    server = DashboardServer((host, port), make_handler(hub, snapshot, describe, frozenset(hosts), routes))
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, name="dashboard-http",
                     daemon=True).start()
    return server
