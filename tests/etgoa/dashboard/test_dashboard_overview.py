"""A fleet of 20 on the dashboard: what a page receives per change stays small.

Each vehicle carries what a long episode leaves (a 300-point path, 40 assessments, a belief map
of 60 hazards), so its whole state is over 10 kB. A page that selected one vehicle must get, per
change of another, that vehicle's overview line only (a few hundred bytes), and the whole state
only of the one it selected; a page in `auto` mode gets whole states only while the fleet is small.
Real server, real sockets: the streams are read as a browser's EventSource reads them.
"""
from __future__ import annotations

import http.client
import json
import threading
import time

import pytest

from etgoa_msgs import feed_schema as fs
from etgoa.commands.dashboard import relay
from etgoa.dashboard import server as srv
from etgoa.dashboard.fleet import Fleet
from etgoa.feed_view import Message
from tests.support.e2e import wait_for

FLEET = 20


def msg(vehicle, channel, payload, missed=None):
    return Message(f"etgoa/{vehicle}/{channel}", vehicle, channel, payload, missed=missed)


def long_episode(fleet: Fleet, vehicle: str) -> None:
    hazards = [[(7 * i) % 50, (11 * i) % 50, 1.5, i % 2] for i in range(60)]
    for step in range(300):
        fleet.update(msg(vehicle, "telemetry", {"time": time.time(), "seq": step + 1, "step": step, "x": step % 50,
                                                "y": step // 50, "goal": "A1", "confidence": 0.8, "hits": 0}))
        if step % 8 == 0:
            fleet.update(msg(vehicle, "assessment", {
                "time": time.time() + step * 1e-3, "seq": step // 8 + 1, "step": step, "trigger": "surprise",
                "chosen": "A1", "goals": [{"name": g, "confidence": 0.5, "label": "uncertain"}
                                          for g in ("A1", "A2", "A3")]}))
    fleet.update(msg(vehicle, "belief", fs.belief_payload(299, hazards)))


class Page:
    """An SSE reader of /events?QUERY: (event, data bytes) in arrival order."""

    def __init__(self, port: int, query: str):
        self.events: list[tuple[str, bytes]] = []
        self._conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        self._conn.request("GET", f"/events{query}")
        self._resp = self._conn.getresponse()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        event = None
        try:
            for raw in self._resp:
                line = raw.rstrip(b"\n")
                if line.startswith(b"event: "):
                    event = line[7:].decode()
                elif line.startswith(b"data: "):
                    self.events.append((event, line[6:]))
        except (OSError, http.client.HTTPException):
            pass

    def after(self, n: int) -> list[tuple[str, bytes]]:
        return self.events[n:]

    def close(self):
        try:
            self._conn.sock.shutdown(2)
        except (OSError, AttributeError):
            pass
        self._conn.close()


@pytest.fixture
def dashboard():
    fleet = Fleet()
    hub = srv.Hub(count=lambda: len(fleet))
    server = srv.serve("127.0.0.1", 0, hub, fleet.snapshot, lambda: {"zenoh": "test"}, summaries=fleet.summaries)
    try:
        yield fleet, hub, server.server_address[1]
    finally:
        hub.close()
        server.shutdown()
        server.server_close()


def test_with_twenty_vehicles_a_change_sends_one_line_and_the_selected_state_only(dashboard):
    fleet, hub, port = dashboard
    for n in range(1, FLEET + 1):
        long_episode(fleet, f"rover{n}")
    whole = len(srv.sse("vehicle", fleet.snapshot(lambda name: name == "rover3")[0]))
    assert whole > 10_000  # what every change of every vehicle would cost if sent whole
    one, auto, every = Page(port, "?detail=rover3"), Page(port, "?detail=auto"), Page(port, "")
    try:
        wait_for(lambda: one.events and auto.events and every.events and hub.streams == 3, 10, "three snapshots")
        for page, states in ((one, ["rover3"]), (auto, []), (every, [f"rover{n}" for n in range(1, FLEET + 1)])):
            kind, data = page.events[0]
            snapshot = json.loads(data)
            assert kind == "fleet" and sorted(v["vehicle"] for v in snapshot["vehicles"]) == sorted(states)
            assert len(snapshot["summaries"]) == FLEET
        snapshot_bytes = len(one.events[0][1])
        assert snapshot_bytes < whole + FLEET * 1000, snapshot_bytes

        seen = {page: len(page.events) for page in (one, auto, every)}
        relay(fleet, hub, msg("rover7", "telemetry", {"time": time.time(), "seq": 301, "step": 300, "x": 1, "y": 7,
                                                      "goal": "A2", "confidence": 0.4}, missed=2))
        wait_for(lambda: len(every.events) >= seen[every] + 2, 10, "rover7's change on every page")
        time.sleep(0.3)  # anything else the server would send for it
        got = {page: page.after(seen[page]) for page in (one, auto, every)}
        assert [k for k, _ in got[one]] == ["summary"] == [k for k, _ in got[auto]]
        line = json.loads(got[one][0][1])
        assert (line["vehicle"], line["step"], line["goal"], line["missed"]) == ("rover7", 300, "A2", 2)
        assert line["assessment"]["trigger"] == "surprise" and line["assessments"] == 38
        assert len(got[one][0][1]) < 1000, len(got[one][0][1])
        assert sorted(k for k, _ in got[every]) == ["summary", "vehicle"]  # the old stream: whole states too

        seen = {page: len(page.events) for page in (one, auto)}
        relay(fleet, hub, msg("rover3", "telemetry", {"time": time.time(), "seq": 301, "step": 300, "x": 2, "y": 2}))
        wait_for(lambda: len(one.events) >= seen[one] + 2, 10, "rover3's change on its page")
        time.sleep(0.3)
        assert sorted(k for k, _ in one.after(seen[one])) == ["summary", "vehicle"]
        assert [k for k, _ in auto.after(seen[auto])] == ["summary"]

        # a change the overview line does not show (a belief map) goes to the selected page alone
        seen = {page: len(page.events) for page in (one, auto)}
        relay(fleet, hub, msg("rover9", "belief", fs.belief_payload(300, [[1, 1, 1, 0]])))
        relay(fleet, hub, msg("rover3", "belief", fs.belief_payload(300, [[1, 1, 1, 0]])))
        wait_for(lambda: len(one.events) > seen[one], 10, "rover3's belief on its page")
        time.sleep(0.3)
        assert [k for k, _ in one.after(seen[one])] == ["vehicle"] and auto.after(seen[auto]) == []
    finally:
        for page in (one, auto, every):
            page.close()


def test_auto_details_every_vehicle_of_a_small_fleet(dashboard):
    fleet, hub, port = dashboard
    for n in (1, 2):
        fleet.update(msg(f"rover{n}", "telemetry", {"time": time.time(), "step": 1, "x": 1, "y": 1}))
    page = Page(port, "?detail=auto")
    try:
        wait_for(lambda: page.events, 10, "the snapshot")
        assert len(json.loads(page.events[0][1])["vehicles"]) == 2
        relay(fleet, hub, msg("rover2", "telemetry", {"time": time.time(), "step": 2, "x": 2, "y": 1}))
        wait_for(lambda: len(page.events) >= 3, 10, "rover2's change")
        assert sorted(k for k, _ in page.events[1:]) == ["summary", "vehicle"]
    finally:
        page.close()


def test_detail_is_read_strictly():
    assert srv.parse_detail("") is None and srv.parse_detail("detail=*") is None
    assert srv.parse_detail("detail=auto") == "auto"
    assert srv.parse_detail("detail=a,b&x=1") == frozenset({"a", "b"})
    assert srv.parse_detail("detail=") == frozenset()
    many = ",".join(f"v{n}" for n in range(100)) + "," + "x" * 500
    assert len(srv.parse_detail("detail=" + many)) == srv.MAX_DETAIL
