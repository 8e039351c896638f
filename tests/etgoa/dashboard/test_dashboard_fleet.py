"""The dashboard's fleet fold and its flags, without a browser: what the page is sent."""
from __future__ import annotations

import argparse

import pytest

from etgoa_msgs import feed_schema as fs
from etgoa.commands.dashboard import configure, main, parse_http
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


MISSION = {"size": [30, 20], "si_threshold": {"craters": 0.05, "dust": 0.05}}


def test_the_evidence_and_its_trigger_are_sent_to_the_page():
    fleet = Fleet()
    state = fleet.fold(msg("mission", dict(MISSION, trigger="evidence")))
    assert state["trigger"] == "evidence" and state["mission"]["trigger"] == "evidence"
    state = fleet.fold(msg("telemetry", {"time": 1.0, "step": 1, "si": {"craters": 1.0, "dust": 0.02},
                                         "evidence": {"craters": 1.0, "dust": 3.2}}))
    assert state["telemetry"]["evidence"] == {"craters": 1.0, "dust": 3.2}
    assert state["threshold"] == {"craters": 0.05, "dust": 0.05}  # the page draws 1/δ from it
    # the page draws from the latest telemetry alone: evidence a telemetry does not carry is not shown
    state = fleet.fold(msg("telemetry", {"time": 2.0, "step": 2, "si": {"craters": 1.0}}))
    assert state["telemetry"]["evidence"] == {}


@pytest.mark.parametrize("trigger", [None, "si", "cusum", 7, {"evidence": 1}, ["evidence"]])
def test_a_mission_that_names_no_known_trigger_is_the_papers_si(trigger):
    fleet = Fleet()
    fleet.fold(msg("mission", MISSION if trigger is None else dict(MISSION, trigger=trigger)))
    state = fleet.fold(msg("telemetry", {"time": 1.0, "step": 1, "si": {"craters": 0.01},
                                         "evidence": {"craters": 3.0}}))
    assert state["trigger"] == "si" and state["mission"]["trigger"] == "si"


def test_with_no_mission_the_evidence_itself_names_the_trigger():
    fleet = Fleet()
    state = fleet.fold(msg("telemetry", {"time": 1.0, "step": 1, "si": {"craters": 0.5}, "evidence": {}}))
    assert state["trigger"] == "si" and state["mission"] is None
    state = fleet.fold(msg("telemetry", {"time": 2.0, "step": 2, "si": {"craters": 0.5}, "evidence": {"craters": 1.4}}))
    assert state["trigger"] == "evidence"


@pytest.mark.parametrize("evidence", ["20", [1.0] * 100_000, 3.5, None, [{"craters": 1.0}],
                                      {"craters": float("nan"), "dust": None, "a": "3.2", "b": {"x": [1] * 1000},
                                       "c": -1.0, "d": float("inf"), "e": 10 ** 400, "f": True,
                                       "k" * 5000: 2.0, **{f"m{i}": 1.0 for i in range(5000)}}])
def test_hostile_evidence_is_dropped_bounded_and_stays_encodable(evidence):
    fleet = Fleet()
    fleet.fold(msg("mission", dict(MISSION, trigger="evidence")))
    state = fleet.fold(msg("telemetry", {"time": 1.0, "step": 1, "si": {"craters": 0.5}, "evidence": evidence}))
    kept = state["telemetry"]["evidence"]
    if not isinstance(evidence, dict):
        assert kept == {}
    else:
        assert len(kept) == 12 and all(len(k) <= 48 for k in kept)  # as the text view: MAX_GOALS_SHOWN, MAX_TEXT
        assert {k: v for k, v in kept.items() if v is not None} == {"k" * 48: 2.0, "m0": 1.0, "m1": 1.0, "m2": 1.0}
    assert sse("vehicle", state).startswith(b"event: vehicle\ndata: {")  # strict JSON (no NaN)


@pytest.mark.parametrize("channel", ["telemetry", "assessment", "event", "mission", "belief", "status"])
@pytest.mark.parametrize("payload", [
    {"step": "x", "x": [1], "y": {"a": 1}, "si": 3, "goals": "many", "time": "soon"},
    {"goals": [None, 5, {"name": None}], "detail": [1], "hazards": [[1, "a"], None, {"kind": 1}]},
    {"size": [1e308, None], "start": "home", "telemetry": [], "assessment": 5, "events": {"a": 1},
     "step": 10 ** 30, "x": float("nan"), "y": float("inf")},
    {"trigger": {"evidence": [1]}, "evidence": {"craters": {"a": [float("nan")]}, "dust": "x"},
     "mission": {"trigger": ["evidence"]}, "telemetry": {"evidence": [float("inf")] * 100}},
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


def test_a_hostile_si_with_thousands_of_marginals_keeps_a_few():
    from etgoa.dashboard.fleet import _si
    from etgoa.feed_values import MAX_GOALS_SHOWN, MAX_TEXT
    got = _si({str(i) + "k" * 5000: 0.5 for i in range(5000)})
    assert len(got) == MAX_GOALS_SHOWN and all(len(k) <= MAX_TEXT for k in got)
