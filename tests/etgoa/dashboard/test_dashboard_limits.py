"""The dashboard under a slow page, idle sockets, a rebinding Host, a flood of ids and huge values.

Each test measures what issue 18 reported: a page that fell behind kept an open stream of pings
for ever; ~1,000 idle sockets starved the server; any Host was served (DNS rebinding); 20,000
vehicle ids were all kept; 62 kB assessments made every event tens of MB; a mission of size
[3e7, 3e7] crashed every new tab. ETGOA_CAMPAIGN=1 scales the floods up.
"""
from __future__ import annotations

import os
import socket
import threading
import time

import pytest

from etgoa.dashboard import server as srv
from etgoa.dashboard.fleet import MAX_GRID, Fleet
from etgoa.feed_view import MAX_VEHICLES, Message

CAMPAIGN = os.environ.get("ETGOA_CAMPAIGN") == "1"
IDLE_SOCKETS = 1000 if CAMPAIGN else 200
IDS = 20_000 if CAMPAIGN else 2_000
BIG = 600 if CAMPAIGN else 60


def msg(channel, payload, vehicle="r1", received=None):
    return Message(f"etgoa/{vehicle}/{channel}", vehicle, channel, payload,
                   received=time.time() if received is None else received)


@pytest.fixture
def dashboard(monkeypatch):
    """A real server on a free loopback port over a Fleet; (server, hub, fleet, port)."""
    monkeypatch.setattr(srv, "IDLE_S", 1.0)
    fleet, hub = Fleet(), srv.Hub()
    server = srv.serve("127.0.0.1", 0, hub, fleet.snapshot, lambda: {"zenoh": "test"})
    try:
        yield server, hub, fleet, server.server_address[1]
    finally:
        hub.close()
        server.shutdown()
        server.server_close()


def request(port, path="/api/fleet", host=None, timeout=5.0) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(f"GET {path} HTTP/1.1\r\nHost: {f'127.0.0.1:{port}' if host is None else host}\r\n"
                     f"Connection: close\r\n\r\n".encode())
        return read_all(sock, timeout)


def read_all(sock, timeout) -> bytes:
    sock.settimeout(timeout)
    chunks = []
    while chunk := sock.recv(65536):
        chunks.append(chunk)
    return b"".join(chunks)


def test_a_page_that_falls_behind_is_closed_and_reconnects_to_a_snapshot(dashboard):
    server, hub, fleet, port = dashboard
    page = socket.create_connection(("127.0.0.1", port))
    page.sendall(f"GET /events HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
    assert _wait(lambda: hub.streams == 1)
    state = fleet.fold(msg("telemetry", {"step": 1, "x": 1, "y": 1, "time": time.time()}))
    state["pad"] = "x" * 20_000  # a big state: the page's queue fills in a few hundred
    sent = 0
    while not hub.dropped_streams and sent < 10_000:  # the page reads nothing meanwhile
        hub.publish(state)
        sent += 1
    assert hub.dropped_streams == 1 and hub.streams == 0
    t0 = time.monotonic()
    # the server lets go of the page although it still reads nothing (its write times out)
    let_go = time.monotonic() - t0 if _wait(lambda: server.active == 0, timeout=10) else None
    try:
        read_all(page, timeout=10.0)  # what was in flight, then the server's close: EventSource reconnects
        closed = time.monotonic() - t0
    except socket.timeout:
        closed = None  # still open: pings only, the browser never reconnects
    finally:
        page.close()
    print(f"\ncampaign: dashboard: a page behind by {sent} events dropped, server let go after "
          f"{let_go if let_go is None else round(let_go, 2)} s, page saw the close after "
          f"{closed if closed is None else round(closed, 2)} s")
    assert let_go is not None and closed is not None and closed < 5.0
    fresh = request(port, "/api/fleet")
    assert b'"vehicle":"r1"' in fresh  # what the reconnecting page starts from


def test_the_host_header_is_checked_against_dns_rebinding(dashboard):
    _, _, fleet, port = dashboard
    fleet.fold(msg("telemetry", {"step": 1}))
    for host in (f"127.0.0.1:{port}", "localhost", f"localhost:{port}", f"[::1]:{port}", "10.0.0.7:8080"):
        assert request(port, host=host).startswith(b"HTTP/1.1 200"), host
    for host in ("evil.example", f"evil.example:{port}", "127.0.0.1.nip.io", ""):
        reply = request(port, host=host)
        assert reply.startswith(b"HTTP/1.1 421") and b"r1" not in reply, host
    assert srv.host_allowed("dash.lab", frozenset({"dash.lab"}))


def test_idle_sockets_neither_starve_the_page_nor_stay(dashboard):
    server, _, _, port = dashboard
    server.max_connections = 50  # so that the cap, not the idle timeout, is met first
    server.RequestHandlerClass.timeout = 3.0
    idle = []
    try:
        for _ in range(IDLE_SOCKETS):
            idle.append(socket.create_connection(("127.0.0.1", port)))
        assert _wait(lambda: server.refused_connections > 0)
        t0 = time.monotonic()
        reply = b""
        while not reply.startswith(b"HTTP/1.1 200") and time.monotonic() - t0 < 10:
            try:  # refused (503) while the cap is full, then served once the idle ones time out
                reply = request(port, timeout=3.0)
            except OSError:
                reply = b""
        served = time.monotonic() - t0
        assert _wait(lambda: server.active == 0, timeout=10)
        print(f"\ncampaign: dashboard: {IDLE_SOCKETS} idle sockets: {server.refused_connections} refused "
              f"(cap {server.max_connections}), page served after {served:.2f} s, all closed after idle "
              f"{server.RequestHandlerClass.timeout} s, threads now {threading.active_count()}")
        assert reply.startswith(b"HTTP/1.1 200") and served < 5.0
        assert server.refused_connections > 0
    finally:
        for sock in idle:
            sock.close()


def test_streams_are_capped(dashboard, monkeypatch):
    _, hub, _, port = dashboard
    monkeypatch.setattr(srv, "MAX_STREAMS", 2)
    pages = [socket.create_connection(("127.0.0.1", port)) for _ in range(3)]
    try:
        for page in pages[:2]:
            page.sendall(f"GET /events HTTP/1.1\r\nHost: localhost\r\n\r\n".encode())
        assert _wait(lambda: hub.streams == 2)
        pages[2].sendall(f"GET /events HTTP/1.1\r\nHost: localhost\r\n\r\n".encode())
        assert read_all(pages[2], 5.0).startswith(b"HTTP/1.1 503") and hub.refused_streams == 1
    finally:
        for page in pages:
            page.close()


def test_the_vehicle_table_is_bounded_like_the_gcs():
    fleet = Fleet()
    for i in range(IDS):
        fleet.fold(msg("telemetry", {"step": 1, "x": 1, "y": 1}, vehicle=f"v{i}", received=1.0 + i))
    fleet.fold(msg("telemetry", {"step": 1}, vehicle="x" * 65))
    print(f"\ncampaign: dashboard: {IDS} vehicle ids -> {len(fleet.vehicles)} kept, {fleet.evicted} evicted")
    assert len(fleet.vehicles) == MAX_VEHICLES and fleet.evicted == IDS - MAX_VEHICLES
    assert f"v{IDS - 1}" in fleet.vehicles and fleet.refused == 1


def test_huge_assessments_keep_every_event_small():
    fleet, hub = Fleet(), srv.Hub()
    goals = [{"name": f"goal-{i:05d}" * 4, "confidence": 0.5, "label": "x" * 20} for i in range(700)]  # ~62 kB
    largest = 0
    for i in range(BIG):
        state = fleet.fold(msg("assessment", {"step": i, "seq": i + 1, "time": 1e9 + i, "goals": goals}))
        largest = max(largest, len(srv.sse("vehicle", state)))
    print(f"\ncampaign: dashboard: {BIG} assessments of ~62 kB: largest event {largest / 1024:.0f} kB")
    assert largest < srv.MAX_EVENT_BYTES
    hub.publish({"vehicle": "r1", "pad": "x" * (srv.MAX_EVENT_BYTES + 1)})
    assert hub.oversize == 1


@pytest.mark.parametrize("size", [[3e7, 3e7], [0, 50], [-1, 5], [50.5, 50], [1e308, 1], [50]])
def test_an_absurd_mission_size_is_not_map_geometry(size):
    state = Fleet().fold(msg("mission", {"size": size, "start": [1e300, 2], "goals": [{"name": "A", "x": 1, "y": 2}]}))
    assert state["mission"]["size"] is None and state["mission"]["start"] is None
    assert Fleet().fold(msg("mission", {"size": [MAX_GRID, 50]}))["mission"]["size"] == [MAX_GRID, 50]
    path = Fleet()
    path.fold(msg("telemetry", {"step": 1, "x": 3e7, "y": 3e7}))
    assert path.vehicles["r1"].path == type(path.vehicles["r1"].path)()  # not a point anyone can draw


def _wait(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_a_browser_survives_absurd_values_and_reconnects_to_a_fresh_snapshot(browser):
    """The page's own clamp (a state that bypassed the fold), and EventSource's reconnection after
    the server closed a stream: the vehicle that appeared meanwhile comes with the new snapshot."""
    raw = {"vehicle": "huge", "mission": {"size": [3e7, 3e7], "goals": []},
           "path": [[1, 3e7, 3e7]], "telemetry": {"step": 1}}
    states = [Fleet().fold(msg("telemetry", {"step": 4, "x": 2, "y": 3}, vehicle="r1")), raw]
    hub = srv.Hub()
    server = srv.serve("127.0.0.1", 0, hub, lambda: list(states), lambda: {"zenoh": "test"})
    try:
        browser.get(f"http://127.0.0.1:{server.server_address[1]}/")
        cards = lambda: {el.get_attribute("data-vehicle") for el in browser.find_elements("css selector", ".card")}
        assert _wait(lambda: cards() == {"r1", "huge"}, timeout=15)
        size = browser.find_element("css selector", "#v-huge svg.map").get_attribute("data-size")
        assert size == f"{MAX_GRID}x{MAX_GRID}"
        states.append(Fleet().fold(msg("telemetry", {"step": 9, "x": 5, "y": 5}, vehicle="r2")))
        t0 = time.monotonic()
        hub.close_streams()  # what a page that fell behind gets
        assert _wait(lambda: "r2" in cards(), timeout=15)
        print(f"\ncampaign: dashboard: browser reconnected to a fresh snapshot {time.monotonic() - t0:.2f} s "
              f"after its stream was closed; a [3e7, 3e7] map drawn as {size}")
    finally:
        hub.close()
        server.shutdown()
        server.server_close()
