"""The feed's map channels (mission, belief) and the evidence trigger over real zenoh sessions,
and the views' folds of them."""
from __future__ import annotations

import json

from etgoa_msgs import feed_schema as fs
from companion.feed import Feed
from etgoa.dashboard.fleet import Fleet
from etgoa.feed_view import FleetView, Message
from tests.support.feed import (
    Collector,
    peer_connecting,
    peer_listening,
    telemetry,
    until_received,
    wait_until,
)

MISSION = {"size": [50, 50], "start": [10, 10], "reach_radius": 2.0, "fov_radius": 10.0, "breaking_hits": 5,
           "goals": [{"name": "A1", "x": 45, "y": 20}], "si_threshold": {"craters": 0.05, "dust": 0.05}}
HAZARDS = [[1.0, 2.0, 2.0, 0], [3.0, 4.0, 1.5, 1], [float("nan"), 1.0, 2.0, 0]]


def test_mission_and_belief_published_kept_for_status_and_folded(endpoint, sessions):
    with Feed(peer_listening(endpoint), "rover1") as feed:
        sub = sessions(peer_connecting(endpoint))
        got = Collector(sub, "etgoa/rover1/**")
        until_received(feed, got)
        assert feed.publish_mission(MISSION)
        assert feed.publish_belief(fs.belief_payload(7, HAZARDS, version=2))
        assert wait_until(lambda: got.json("etgoa/rover1/belief"))
        (mission,) = got.json("etgoa/rover1/mission")
        (belief,) = got.json("etgoa/rover1/belief")
        status = json.loads(feed.status_text())
        assert feed.map_counts == {"mission": 1, "belief": 1}
        assert set(status["counts"]) == {"assessment", "telemetry", "event"}  # the documented keys, unchanged
    assert {k: mission[k] for k in MISSION} == MISSION and mission["seq"] == 1 and mission["schema"] == 1
    assert belief["hazards"] == [{"kind": "crater", "x": 1.0, "y": 2.0, "r": 2.0},
                                 {"kind": "dust", "x": 3.0, "y": 4.0, "r": 1.5}]  # the NaN row left out
    assert status["mission"] == mission and status["belief"] == belief

    state = Fleet().fold(Message("etgoa/rover1/status", "rover1", "status", status))
    assert state["mission"]["size"] == [50.0, 50.0] and state["threshold"] == {"craters": 0.05, "dust": 0.05}
    assert state["belief"]["hazards"] == belief["hazards"] and state["mission_source"] == "feed"


def test_mission_payload_from_the_demo_spec():
    from mission_specs import load_spec
    from tests.support import DEMO

    payload = fs.mission_payload(load_spec(DEMO))
    assert payload["size"] == [50, 50] and payload["start"] == [10, 10] and payload["fov_radius"] == 10.0
    assert [(g["name"], g["x"], g["y"]) for g in payload["goals"]] == [("A1", 45, 20), ("A2", 14, 40), ("A3", 38, 47)]
    assert payload["si_threshold"] == {"craters": 0.05, "dust": 0.05}
    assert json.loads(fs.encode(payload)) == payload


def test_the_evidence_trigger_and_levels_cross_the_feed_to_both_views(endpoint, sessions):
    """Under the evidence trigger: the mission names it, telemetry carries the levels (an infinite
    one as null), and the dashboard and the text view show them, live and from the status reply."""
    with Feed(peer_listening(endpoint), "rover1") as feed:
        sub = sessions(peer_connecting(endpoint))
        got = Collector(sub, "etgoa/rover1/**")
        until_received(feed, got)
        assert feed.publish_mission(dict(MISSION, trigger="evidence"))
        assert feed.publish_telemetry(telemetry(5, si={"craters": 1.0, "dust": 0.02},
                                                evidence={"craters": float("inf"), "dust": 3.2}))
        assert wait_until(lambda: got.json("etgoa/rover1/mission")
                          and any(t["step"] == 5 for t in got.json("etgoa/rover1/telemetry")))
        (mission,) = got.json("etgoa/rover1/mission")
        (sent,) = [t for t in got.json("etgoa/rover1/telemetry") if t["step"] == 5]
        status = fs.decode(feed.status_text())
    assert sent["evidence"] == {"craters": None, "dust": 3.2}  # JSON has no infinity
    live = [Message("etgoa/rover1/mission", "rover1", "mission", mission),
            Message("etgoa/rover1/telemetry", "rover1", "telemetry", sent)]

    for messages in (live, [Message("etgoa/rover1/status", "rover1", "status", status)]):
        fleet, view = Fleet(), FleetView()
        for m in messages:
            fleet.fold(m)
            view.fold(m)
        (state,) = fleet.snapshot()
        assert state["trigger"] == "evidence" and state["threshold"] == {"craters": 0.05, "dust": 0.05}
        assert state["telemetry"]["evidence"] == {"craters": None, "dust": 3.2}
        text = " ".join(view.table(120).split())
        assert "evidence craters -, dust 3.2 of 20 to re-assess" in text and "<=" not in text
