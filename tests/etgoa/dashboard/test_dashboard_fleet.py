"""The dashboard's fleet fold and its flags, without a browser: what the page is sent."""
from __future__ import annotations

import argparse

import pytest

from companion import feed_schema as fs
from etgoa.dashboard.command import configure, main, parse_http
from etgoa.dashboard.fleet import Fleet
from etgoa.dashboard.server import sse
from etgoa.feed_view import Message


def msg(channel, payload, vehicle="r1"):
    return Message(f"etgoa/{vehicle}/{channel}", vehicle, channel, payload)


def test_telemetry_and_assessments_build_path_history_and_summary():
    fleet = Fleet()
    for step in range(3):
        fleet.fold(msg("telemetry", {"time": 10.0 + step, "step": step, "x": step, "y": 1, "goal": "A2",
                                     "si": {"craters": 0.01}}))
    state = fleet.fold(msg("assessment", {"time": 13.0, "step": 2, "trigger": "surprise", "chosen": "A2",
                                          "goals": [{"name": "A1", "confidence": 0.4},
                                                    {"name": "A2", "confidence": 0.8, "label": "likely"}]}))
    assert state["path"] == [[0, 0.0, 1.0], [1, 1.0, 1.0], [2, 2.0, 1.0]]
    assert state["history"] == [{"step": 2, "time": 13.0, "trigger": "surprise", "chosen": "A2",
                                 "confidence": {"A1": 0.4, "A2": 0.8}}]
    assert (state["goal"], state["confidence"], state["label"]) == ("A2", 0.8, "likely")
    assert state["feed_time"] == 13.0
    # the status reply repeating the same assessment adds nothing; an older telemetry is ignored
    assert fleet.fold(msg("status", {"assessment": {"time": 13.0, "step": 2, "goals": []},
                                     "telemetry": {"time": 1.0, "step": 0, "x": 9, "y": 9}})) is None
    # a new episode (step back to 0) starts a new path and history
    state = fleet.fold(msg("telemetry", {"time": 20.0, "step": 0, "x": 5, "y": 5}))
    assert state["path"] == [[0, 5.0, 5.0]] and state["history"] == []


def test_link_events_mission_belief_and_status():
    fleet = Fleet()
    state = fleet.fold(msg("event", {"time": 1.0, "kind": "link_lost", "detail": {"since_s": 2.5}}))
    assert state["link"] == "lost"
    assert fleet.fold(msg("event", {"time": 1.0, "kind": "link_lost", "detail": {}})) is None  # duplicate
    mission = {"size": [30, 20], "start": [1, 2], "goals": [{"name": "G", "x": 3, "y": 4}, {"name": "bad"}],
               "fov_radius": 6, "si_threshold": {"craters": 0.05}}
    state = fleet.fold(msg("status", {"mission": mission, "belief": fs.belief_payload(3, [[1, 2, 2, 0]]),
                                      "events": [{"time": 2.0, "kind": "link_restored"}]}))
    assert state["mission"]["goals"] == [{"name": "G", "x": 3.0, "y": 4.0}] and state["mission_source"] == "feed"
    assert state["threshold"] == {"craters": 0.05} and state["link"] == "ok"
    assert state["belief"]["hazards"] == [{"kind": "crater", "x": 1.0, "y": 2.0, "r": 2.0}]
    assert [e["kind"] for e in state["events"]] == ["link_lost", "link_restored"]


@pytest.mark.parametrize("channel", ["telemetry", "assessment", "event", "mission", "belief", "status"])
@pytest.mark.parametrize("payload", [
    {"step": "x", "x": [1], "y": {"a": 1}, "si": 3, "goals": "many", "time": "soon"},
    {"goals": [None, 5, {"name": None}], "detail": [1], "hazards": [[1, "a"], None, {"kind": 1}]},
    {"size": [1e308, None], "start": "home", "telemetry": [], "assessment": 5, "events": {"a": 1},
     "step": 10 ** 30, "x": float("nan"), "y": float("inf")},
])
def test_malformed_payloads_never_raise_and_stay_encodable(channel, payload):
    fleet = Fleet()
    state = fleet.fold(msg(channel, payload))
    assert state is None or state["vehicle"] == "r1"
    for st in fleet.snapshot():
        assert sse("vehicle", st).startswith(b"event: vehicle\ndata: {")  # strict JSON (no NaN)


def test_http_address_is_loopback_unless_allowed():
    assert parse_http("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert parse_http("[::1]:0") == ("::1", 0) and parse_http("localhost:9") == ("localhost", 9)
    for bad in ("8080", "127.0.0.1:x", "127.0.0.1:70000", "example.com:80"):
        with pytest.raises(ValueError):
            parse_http(bad)
    with pytest.raises(ValueError, match="--allow-remote"):
        parse_http("0.0.0.0:8080")
    assert parse_http("0.0.0.0:8080", allow_remote=True) == ("0.0.0.0", 8080)


def test_bad_flags_exit_2(capsys):
    parser = argparse.ArgumentParser()
    configure(parser)
    assert main(parser.parse_args(["--http", "10.0.0.1:80"])) == 2
    assert main(parser.parse_args(["--vehicle", "a/b"])) == 2
    assert main(parser.parse_args(["--spec", "/nonexistent.toml"])) == 2
    assert "etgoa dashboard:" in capsys.readouterr().err
