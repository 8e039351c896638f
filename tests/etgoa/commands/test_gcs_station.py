"""etgoa.ground_station.GroundStation in-process (what `etgoa gcs` and the dashboard share) on real sessions."""
from __future__ import annotations

import json
import time

from companion.feed import Feed
from etgoa_msgs.zenoh_config import make_config
from etgoa.feed_view import FleetView
from etgoa.ground_station import GroundStation
from tests.support.feed import telemetry


def pump(station: GroundStation, view: FleetView, until, timeout: float = 8.0) -> list:
    got = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        message = station.get(timeout=0.05)
        if message is not None:
            got.append(message)
            view.fold(message)
        if until(got):
            return got
    raise AssertionError(f"timed out; got {[(m.vehicle, m.channel) for m in got]}")


class Dropped:
    """Stands in for a publisher whose messages are lost on the way (congestion)."""
    def put(self, *_args, **_kwargs):
        return None


def test_a_seq_gap_in_events_is_filled_from_status(router, sessions):
    feed = Feed(make_config("client", connect=[router.endpoint]), "r1")
    station = GroundStation(router.session).start()  # the view hosted on the router itself
    view = FleetView(events_shown=10)
    try:
        pump(station, view, lambda got: any(m.channel == "status" for m in got))
        feed.publish_event("started", {"step": 0})
        pump(station, view, lambda got: any(m.channel == "event" for m in got))
        real = feed._publishers["event"]
        feed._publishers["event"] = Dropped()
        feed.publish_event("goal_changed", {"step": 4, "from": "A1", "to": "A2"})  # lost
        feed.publish_event("broken", {"step": 5})  # lost
        feed._publishers["event"] = real
        feed.publish_event("delivered", {"step": 9})
        got = pump(station, view, lambda got: len(view.vehicles["r1"].events) == 4)
        assert [m.channel for m in got if m.channel in ("event", "status")] == ["event", "status"]
    finally:
        station.close()
        feed.close()
    assert station.gaps == 2
    assert [e["kind"] for e in view.vehicles["r1"].events] == ["started", "goal_changed", "broken", "delivered"]
    # the repair does not hide the loss: what the live feed never brought is counted, and shown
    assert station.missed.of("r1") == 2 and view.vehicles["r1"].missed == 2
    assert view.missed_line() == "1 vehicle; feed messages missed (seq gaps): r1 2"


def test_missed_telemetry_is_counted_per_vehicle_and_carried_by_each_message(router, sessions):
    feeds = {v: Feed(make_config("client", connect=[router.endpoint]), v) for v in ("r1", "r2")}
    station = GroundStation(router.session).start()
    view = FleetView()
    try:
        pump(station, view, lambda got: {m.vehicle for m in got if m.channel == "status"} == {"r1", "r2"})
        for step in range(3):
            for feed in feeds.values():
                feed.publish_telemetry(telemetry(step))
        real = feeds["r2"]._publishers["telemetry"]
        feeds["r2"]._publishers["telemetry"] = Dropped()
        for step in range(3, 8):  # five of r2's lost on the way
            feeds["r2"].publish_telemetry(telemetry(step))
        feeds["r2"]._publishers["telemetry"] = real
        feeds["r2"].publish_telemetry(telemetry(8))
        got = pump(station, view, lambda got: any(m.vehicle == "r2" and m.channel == "telemetry"
                                                  and m.payload.get("step") == 8 for m in got))
    finally:
        station.close()
        for feed in feeds.values():
            feed.close()
    assert station.missed.of("r1") == 0 and station.missed.of("r2") == 5
    assert got[-1].missed == 5 and {v: s.missed for v, s in view.vehicles.items()} == {"r1": 0, "r2": 5}
    assert station.gaps == 0  # telemetry gaps ask no status: the next telemetry replaces what was lost


def test_one_alive_message_per_transition_and_status_asked_again_until_answered(router, sessions):
    ground = sessions(router.client_config())
    vehicle = sessions(router.client_config())
    token = vehicle.liveliness().declare_token("etgoa/slow/alive")  # its queryable comes later
    station = GroundStation(ground, status_timeout=0.3).start()
    view = FleetView()
    got = pump(station, view, lambda got: any(m.channel == "alive" for m in got), 5)
    time.sleep(0.4)  # the first status query finds nobody
    answer = json.dumps({"schema": 1, "vehicle": "slow", "goal": "A3", "telemetry": {"step": 12, "goal": "A3"}})
    queryable = vehicle.declare_queryable("etgoa/slow/status", lambda q: (q.reply("etgoa/slow/status", answer), q.drop()))
    got += pump(station, view, lambda got: any(m.channel == "status" for m in got), 5)
    assert view.vehicles["slow"].step == 12 and view.vehicles["slow"].goal == "A3"
    token.undeclare()
    got += pump(station, view, lambda got: any(m.channel == "alive" and m.alive is False for m in got), 5)
    time.sleep(0.3)
    while (m := station.get(timeout=0.05)) is not None:
        got.append(m)
    alive = [m.alive for m in got if m.channel == "alive"]
    assert alive == [True, False]  # the start query and the history subscriber overlap: reported once
    assert view.vehicles["slow"].alive is False
    queryable.undeclare()
    station.close()


def test_prefix_and_vehicle_filter(router, sessions):
    ground = sessions(router.client_config())
    feeds = [Feed(make_config("client", connect=[router.endpoint]), v, prefix="fleet/site1") for v in ("a", "b")]
    other = Feed(make_config("client", connect=[router.endpoint]), "a")  # under etgoa/: not ours
    station = GroundStation(ground, prefix="fleet/site1", vehicle="b").start()
    view = FleetView()
    try:
        def telemetry_seen(got):
            for feed in (*feeds, other):
                feed.publish_telemetry(telemetry(1))
            return any(m.channel == "telemetry" for m in got) and any(m.channel == "status" for m in got)
        got = pump(station, view, telemetry_seen)
    finally:
        station.close()
        for feed in (*feeds, other):
            feed.close()
    assert {m.vehicle for m in got} == {"b"} and {m.key.split("/")[0] for m in got} == {"fleet"}
    assert list(view.vehicles) == ["b"]
