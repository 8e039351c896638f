"""The story the dashboard tells (etgoa/dashboard/story.py), folded without a browser, and the replay
of a recorded run (etgoa/dashboard/replay.py) from a real MCAP file."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from etgoa_msgs import feed_schema as fs
from etgoa.dashboard.fleet import Fleet
from etgoa.dashboard.story import SERIES_KEPT, pmf_hits_quantiles
from etgoa.feed_view import Message
from tests.etgoa.dashboard.story_episode import END, RETARGET, script
from tests.support import ROOT


def msg(channel, payload, vehicle="r1", t=0.0):
    if channel == "event":
        payload = fs.event_message(vehicle, payload["kind"], {"step": payload["step"], "detail": payload["detail"]}, t)
    else:
        payload = fs.envelope(vehicle, payload, t)
    return Message(f"etgoa/{vehicle}/{channel}", vehicle, channel, payload, received=t)


def fold_script(last=END):
    fleet, state = Fleet(), None
    for i, (channel, payload) in enumerate(script(last)):
        state = fleet.fold(msg(channel, payload, t=1000.0 + i)) or state
    return state


def test_the_story_of_a_retarget_and_a_delivery():
    story = fold_script()["story"]
    # the goal chosen at each assessment, from its step: A3 at 0 and 11, A2 from the re-target on
    assert story["chosen"] == [[0, "A3"], [11, "A3"], [RETARGET, "A2"]]
    # one change, at the step it happened (the assessment and its event agree: one entry)
    assert story["changes"] == [{"step": RETARGET, "from": "A3", "to": "A2", "trigger": "outlook"}]
    series = story["series"]
    assert series["step"] == list(range(END + 1)) and series["stride"] == 1
    assert len(series["si"]["craters"]) == len(series["evidence"]["dust"]) == END + 1
    assert series["si"]["craters"][10] == pytest.approx(0.8) and series["hits"][19:21] == [0, 1]
    # the chosen goal's forecast at each assessment
    assert [(f["step"], f["goal"], f["steps_to_goal"]) for f in story["forecasts"]] == \
        [(0, "A3", [60, 70, 85]), (11, "A3", [60, 70, 85]), (RETARGET, "A2", [8, 12, 18])]
    assert story["modes"] == [[0, "HOLD", False], [1, "AUTO", True], [END, "HOLD", True]]
    assert story["items"] == [[0, 1], [RETARGET, 2]]
    assert story["ended"] == {"kind": "delivered", "step": END, "goal": "A2", "hits": 1}


def test_before_the_retarget_nothing_of_it_shows():
    story = fold_script(RETARGET - 1)["story"]
    assert story["chosen"] == [[0, "A3"], [11, "A3"]] and story["changes"] == [] and story["ended"] is None


def test_a_late_joiner_knows_the_change_from_the_assessment_it_got():
    fleet = Fleet()
    last = next(p for c, p in script() if c == "assessment" and p["step"] == RETARGET)
    state = fleet.fold(msg("status", {"assessment": fs.envelope("r1", last, 5.0)}))
    assert state["story"]["chosen"] == [[RETARGET, "A2"]]
    assert state["story"]["changes"] == [{"step": RETARGET, "from": "A3", "to": "A2", "trigger": "outlook"}]


def test_a_long_run_keeps_its_whole_span_in_a_bounded_series():
    fleet = Fleet()
    for step in range(2 * SERIES_KEPT + 500):
        state = fleet.fold(msg("telemetry", {"step": step, "x": 1, "y": 1, "si": {"craters": 0.5}}, t=1000.0 + step))
    series = state["story"]["series"]
    assert len(series["step"]) <= SERIES_KEPT and series["stride"] == 4
    assert series["step"][0] == 0 and series["step"][-1] >= 2 * SERIES_KEPT + 500 - 4
    assert len(json.dumps(state)) < 400_000


def test_a_new_episode_starts_a_new_story():
    fleet = Fleet()
    for channel, payload in script():
        fleet.fold(msg(channel, payload))
    state = fleet.fold(msg("telemetry", {"step": 0, "x": 1, "y": 1}, t=5000.0))
    assert state["story"]["chosen"] == [] and state["story"]["ended"] is None and state["story"]["series"]["step"] == [0]


@pytest.mark.parametrize("bad", [
    {"forecast": {"hits": [3, 1, 0], "steps_to_goal": "x"}},  # decreasing quantiles, not a list
    {"forecast": [1, 2, 3], "outcomes": {"crater_hits": {"pmf": [0.5, "x"]}}},
    {"outcomes": {"crater_hits": {"pmf": [-1, 2]}}}, {"outcomes": 7}])
def test_a_forecast_that_is_not_one_is_left_out(bad):
    fleet = Fleet()
    state = fleet.fold(msg("assessment", {"step": 3, "chosen": "G", "goals": [{"name": "G", "confidence": 0.5, **bad}]}))
    assert state["story"]["chosen"] == [[3, "G"]] and state["story"]["forecasts"] == []


def test_garbage_in_the_story_fields_does_not_raise():
    fleet = Fleet()
    for payload in ({"step": 1, "mode": {"a": 1}, "armed": "yes", "mission_item": 1e300, "hits": "3",
                     "evidence": [1], "si": "x"}, {"step": True}, {"step": 2 ** 60}):
        fleet.fold(msg("telemetry", payload))
    fleet.fold(msg("event", {"kind": "goal_changed", "step": 4, "detail": {"to": None}}))
    state = fleet.fold(msg("event", {"kind": "delivered", "step": "x", "detail": {"goal": ["A"], "hits": "many"}}))
    assert state["story"]["modes"][0][1:] == ["{'a': 1}", None] and state["story"]["changes"] == []
    assert state["story"]["ended"] == {"kind": "delivered", "step": None, "goal": "['A']", "hits": None}


def test_hits_quantiles_from_an_older_companions_pmf():
    # crater_hits classes are 5 - hits, worst first: P(0 hits) 0.7, P(1) 0.2, P(5) 0.1
    assert pmf_hits_quantiles({"pmf": [0.1, 0, 0, 0, 0.2, 0.7]}) == [0.0, 0.0, 1.0]
    assert pmf_hits_quantiles({"pmf": [0.5, 0, 0, 0, 0, 0.5]}) == [0.0, 0.0, 5.0]
    fleet = Fleet()
    state = fleet.fold(msg("assessment", {"step": 0, "chosen": "G", "goals": [
        {"name": "G", "outcomes": {"crater_hits": {"pmf": [0.1, 0, 0, 0, 0.2, 0.7]}}}]}))
    assert state["story"]["forecasts"][0]["source"] == "pmf" and state["story"]["forecasts"][0]["steps_to_goal"] is None


def test_the_companions_forecast_is_the_rollouts_quantiles():
    from companion.goa import rollout_forecast

    delivered = np.array([1, 1, 1, 1, 0] * 20, bool)
    hits = np.array([0, 0, 1, 2, 5] * 20)
    reach = np.array([10, 12, 14, 30, 99] * 20)
    f = rollout_forecast(delivered, hits, reach)
    assert f["hits"] == [0, 0, 5] and f["steps_to_goal"] == [10, 13, 30] or f["steps_to_goal"] == [10, 12, 30]
    assert f["rollouts"] == 100 and f["quantiles"] == [0.1, 0.5, 0.9]
    assert rollout_forecast(np.zeros(5, bool), np.zeros(5), np.zeros(5))["steps_to_goal"] is None


# ---- replay of a recorded run ----------------------------------------------------------------------

def write_record(path, last=END):
    pytest.importorskip("mcap")
    from etgoa.records.mcap_writer import McapRecordWriter

    writer = McapRecordWriter(path, {"spec": "story", "seed": 1, "vehicle_id": "r1"})
    for i, (channel, payload) in enumerate(script(last)):
        writer.feed("r1", channel, msg(channel, payload, t=1000.0 + i).payload, 1000.0 + i)
    writer.close()
    return path


def test_replay_shows_each_step_as_the_live_page_did(tmp_path):
    from etgoa.dashboard.replay import Replay

    replay = Replay(write_record(tmp_path / "run.mcap"))
    assert (replay.first_step, replay.last_step, replay.vehicles) == (0, END, ["r1"])
    live = fold_script(RETARGET - 1)
    for state in (replay.at(RETARGET - 1)[0], replay.at(RETARGET - 1)[0]):  # forward, then again from the start
        assert state["telemetry"]["step"] == RETARGET - 1 and state["story"]["chosen"] == live["story"]["chosen"]
        assert state["history"] == live["history"] and state["story"]["series"] == live["story"]["series"]
    assert replay.at(RETARGET)[0]["story"]["changes"][0]["step"] == RETARGET
    assert replay.at(3)[0]["telemetry"]["step"] == 3  # back: folded again from the start
    assert replay.at(10 ** 6)[0]["story"]["ended"]["kind"] == "delivered"  # clamped to the last step
    status, body, _ = replay.route({"step": "12"})
    assert status == 200 and json.loads(body)["vehicles"][0]["telemetry"]["step"] == 12
    assert replay.route({"step": "1; drop"})[0] == 400


def test_replay_of_a_file_that_is_not_a_record_is_one_line(tmp_path):
    bad = tmp_path / "run.mcap"
    bad.write_bytes(b"not an mcap file at all")
    empty = write_record(tmp_path / "empty.mcap", last=-1)  # a mission and an event, no telemetry
    for path, says in ((bad, "not an MCAP file"), (empty, "no telemetry in the record"), (tmp_path / "none.mcap", "none.mcap")):
        out = subprocess.run([sys.executable, "-m", "etgoa.cli", "dashboard", "--replay", str(path), "--http",
                              "127.0.0.1:0", "--duration", "1"], capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert out.returncode == 2, out.stderr
        assert out.stderr.count("\n") == 1 and says in out.stderr and str(path) in out.stderr, out.stderr


def test_a_replay_answer_is_bounded_like_the_live_stream(tmp_path, monkeypatch):
    from etgoa.dashboard import replay as replay_module
    from etgoa.records.mcap_writer import McapRecordWriter

    writer = McapRecordWriter(tmp_path / "fleet.mcap")
    for v in range(5):
        for i, (channel, payload) in enumerate(script(3)):
            writer.feed(f"r{v}", channel, msg(channel, payload, vehicle=f"r{v}", t=1000.0 + i).payload, 1000.0 + i)
    writer.close()
    replay = replay_module.Replay(tmp_path / "fleet.mcap")
    one = len(fs.encode(replay.at(3)[0]))
    monkeypatch.setattr(replay_module, "MAX_REPLY_BYTES", int(2.5 * one))
    got = json.loads(replay.route({"step": "3"})[1])
    assert [s["vehicle"] for s in got["vehicles"]] == ["r0", "r1"] and got["omitted"] == 3
