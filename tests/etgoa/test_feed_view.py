"""etgoa.feed_view: feed messages folded into a fleet's state and rendered, whatever their types."""
from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from etgoa.feed_view import FleetView, Message
from etgoa_msgs import feed_schema as fs

ASSESSMENT = {"step": 4, "trigger": "surprise", "si": {"craters": 0.02, "dust": None},
              "goals": [{"name": "A1", "confidence": 0.41, "label": "unlikely", "success_probability": 0.41},
                        {"name": "A2", "confidence": 0.83, "label": "likely", "success_probability": 0.83}],
              "chosen": "A2", "goal_changed": True, "rollouts": 1000, "compute_ms": 41.5}
TELEMETRY = {"step": 5, "x": 3, "y": 4, "lat": 1.0, "lon": 2.0, "craters": 1, "dust": 0, "hits": 0,
             "si": {"craters": 0.03, "dust": 0.1}, "mode": "AUTO", "mission_item": 2, "goal": "A2", "confidence": 0.8}

json_leaf = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                      st.text(max_size=5))
json_like = st.recursive(json_leaf, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                            st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                         max_leaves=12)


def fold_all(view, vehicle, *items):
    for channel, payload in items:
        view.fold(Message(f"etgoa/{vehicle}/{channel}", vehicle, channel, payload))


def test_view_folds_messages_into_vehicle_state_and_renders():
    view = FleetView(events_shown=2)
    view.fold(Message("etgoa/r1/alive", "r1", "alive", alive=True))
    fold_all(view, "r1", ("assessment", fs.envelope("r1", ASSESSMENT, now=10.0)),
             ("telemetry", fs.envelope("r1", TELEMETRY, now=11.0)),
             ("event", fs.event_message("r1", "goal_changed", {"step": 4, "from": "A1", "to": "A2"}, now=10.5)))
    fold_all(view, "r2", ("telemetry", fs.envelope("r2", {"step": 1, "goal": "B1"}, now=11.0)))
    r1 = view.vehicles["r1"]
    assert (r1.alive, r1.goal, r1.confidence, r1.label, r1.step) == (True, "A2", 0.8, "likely", 5)
    assert r1.si == {"craters": 0.03, "dust": 0.1} and r1.position == (3, 4) and r1.mode == "AUTO"
    assert [e["kind"] for e in r1.events] == ["goal_changed"]
    text = "\n".join(view.lines())
    assert "r1: yes step 5 goal A2 conf 0.80 likely" in text
    assert "A1 0.41 unlikely | A2 0.83 likely  -> A2  (surprise @4, 1000 rollouts, 42 ms)" in text
    assert "goal_changed" in text and "r2: ? step 1 goal B1" in text
    table = view.table(100).splitlines()
    assert table[0].startswith("VEHICLE") and any(row.startswith("r1 ") for row in table)
    assert any(row.startswith("r2 ") for row in table) and all(len(row) <= 100 for row in table)
    view.fold(Message("etgoa/r1/alive", "r1", "alive", alive=False))
    assert "r1: GONE" in "\n".join(view.lines())


def test_view_status_fills_a_late_joiner_without_duplicates_or_going_back():
    view = FleetView()
    event = fs.event_message("r1", "started", {"step": 0}, now=5.0)
    live = fs.envelope("r1", dict(TELEMETRY, step=7), now=20.0)
    fold_all(view, "r1", ("event", event), ("telemetry", live))
    status = {"schema": 1, "vehicle": "r1", "goal": "A2", "assessment": fs.envelope("r1", ASSESSMENT, now=10.0),
              "telemetry": fs.envelope("r1", TELEMETRY, now=11.0),  # older than the live one
              "events": [event, fs.event_message("r1", "goal_changed", {"step": 4}, now=9.0)]}
    fold_all(view, "r1", ("status", status))
    r1 = view.vehicles["r1"]
    assert r1.step == 7 and r1.assessment["trigger"] == "surprise"
    assert [e["kind"] for e in r1.events] == ["started", "goal_changed"]


@settings(max_examples=100, deadline=None)
@given(channel=st.sampled_from(["assessment", "telemetry", "event", "status", "other"]),
       payload=st.dictionaries(st.sampled_from(["step", "goal", "goals", "si", "x", "y", "time", "chosen",
                                                "confidence", "events", "assessment", "telemetry", "kind",
                                                "detail", "hits", "rollouts", "compute_ms", "trigger"]),
                               json_like, max_size=8))
def test_view_never_crashes_on_wrong_types(channel, payload):
    view = FleetView()
    view.fold(Message(f"etgoa/v/{channel}", "v", channel, payload))
    view.lines()
    view.table()


def test_number_formatting_ignores_bools_and_nan():
    view = FleetView()
    fold_all(view, "v", ("telemetry", {"goal": "A", "confidence": math.nan, "si": {"craters": True}}))
    line = view.lines()[0]
    assert "conf - " in line and "nan" not in line.lower()
    assert "True" not in line and "1.000" not in line  # a bool is no SI value
