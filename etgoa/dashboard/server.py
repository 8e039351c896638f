"""The dashboard's HTTP side: the page, its assets, a JSON snapshot and a server-sent-events stream.

    GET /              index.html            GET /static/<file>   the page's CSS and JS
    GET /api/fleet     every vehicle's state (JSON, what a page starts from)
    GET /events        text/event-stream: "fleet" (the snapshot) once, then one "vehicle"
                       event per change (that vehicle's whole state), ": ping" every 15 s

Standard library only (`http.server.ThreadingHTTPServer`, one thread per connection; see
docs/dashboard.md for why). `Hub.publish(state)` encodes a change once and hands the bytes to
every stream's own bounded queue, so a slow browser never holds up the feed or the others:
one that falls `QUEUE` events behind is dropped and its EventSource reconnects (and gets a
fresh snapshot).
"""
from __future__ import annotations

import mimetypes
import queue
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Callable

from etgoa_msgs import feed_schema as fs

STATIC = Path(__file__).with_name("static")
QUEUE = 256  # SSE events buffered per browser before it is dropped
PING_S = 15.0


def sse(event: str, data: object) -> bytes:
    """One server-sent event; the JSON is one line, so one `data:` field carries it."""
    text = fs.encode(data)  # strict JSON that never raises (NaN and infinities as null)
    return f"event: {event}\ndata: {text}\n\n".encode()


class Hub:
    """Fans encoded events out to the open streams."""

    def __init__(self):
        self._lock = threading.Lock()
        self._streams: set[queue.Queue] = set()
        self.closed = threading.Event()
        self.sent = 0
        self.dropped_streams = 0

    def open(self) -> queue.Queue:
        q: queue.Queue = queue.Queue(QUEUE)
        with self._lock:
            self._streams.add(q)
        return q

    def close_stream(self, q: queue.Queue) -> None:
        with self._lock:
            self._streams.discard(q)

    def publish(self, state: dict) -> None:
        data = sse("vehicle", state)
        with self._lock:
            streams = list(self._streams)
        for q in streams:
            try:
                q.put_nowait(data)
                self.sent += 1
            except queue.Full:  # a browser that stopped reading: let it reconnect
                self.close_stream(q)
                self.dropped_streams += 1
                try:
                    q.put_nowait(None)
                except queue.Full:
                    pass

    @property
    def streams(self) -> int:
        with self._lock:
            return len(self._streams)

    def close(self) -> None:
        self.closed.set()
        with self._lock:
            streams, self._streams = list(self._streams), set()
        for q in streams:
            try:
                q.put_nowait(None)
            except queue.Full:
                pass


def make_handler(hub: Hub, snapshot: Callable[[], list], describe: Callable[[], dict]):
    class Handler(BaseHTTPRequestHandler):
        server_version = "etgoa-dashboard"
        protocol_version = "HTTP/1.1"

        def log_message(self, format: str, *args) -> None:  # quiet: no line per request
            pass

        def do_GET(self) -> None:
            path = self.path.split("?", 1)[0]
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
            try:
                self.send_response(HTTPStatus.OK)
                self.send_header("Content-Type", "text/event-stream")
                self.send_header("Cache-Control", "no-store")
                self.send_header("X-Accel-Buffering", "no")
                self.end_headers()
                self.wfile.write(b"retry: 1000\n\n" + sse("fleet", {"about": describe(), "vehicles": snapshot()}))
                self.wfile.flush()
                while not hub.closed.is_set():
                    try:
                        data = q.get(timeout=PING_S)
                    except queue.Empty:
                        data = b": ping\n\n"  # keeps proxies and dead-peer detection honest
                    if data is None:
                        break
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


def serve(host: str, port: int, hub: Hub, snapshot: Callable[[], list],
          describe: Callable[[], dict]) -> DashboardServer:
    """Bind (OSError when the port is taken) and serve on a background thread; `shutdown()` stops it."""
    server = DashboardServer((host, port), make_handler(hub, snapshot, describe))
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, name="dashboard-http",
                     daemon=True).start()
    return server
