"""etgoa_msgs.feed_schema: envelopes, events, encoding, decoding, keys, summaries (etgoa.feed_view: tests/etgoa/test_feed_view.py)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etgoa_msgs import feed_schema as fs

ASSESSMENT = {"step": 4, "trigger": "surprise", "si": {"craters": 0.02, "dust": None},
              "goals": [{"name": "A1", "confidence": 0.41, "label": "unlikely", "success_probability": 0.41},
                        {"name": "A2", "confidence": 0.83, "label": "likely", "success_probability": 0.83}],
              "chosen": "A2", "goal_changed": True, "rollouts": 1000, "compute_ms": 41.5}
TELEMETRY = {"step": 5, "x": 3, "y": 4, "lat": 1.0, "lon": 2.0, "craters": 1, "dust": 0, "hits": 0,
             "si": {"craters": 0.03, "dust": 0.1}, "mode": "AUTO", "mission_item": 2, "goal": "A2", "confidence": 0.8}


def test_envelope_puts_schema_vehicle_time_first_and_wins_over_payload():
    msg = fs.envelope("rover1", {"step": 3, "schema": 99, "vehicle": "other", "time": 12.5}, now=1.0)
    assert list(msg)[:3] == ["schema", "vehicle", "time"]
    assert (msg["schema"], msg["vehicle"], msg["time"], msg["step"]) == (1, "rover1", 12.5, 3)
    assert fs.envelope("rover1", {}, now=7.0)["time"] == 7.0


def test_event_moves_unknown_keys_into_detail():
    msg = fs.event_message("r", "goal_changed", {"step": 9, "from": "A1", "to": "A2"}, now=1.0)
    assert msg == {"schema": 1, "vehicle": "r", "time": 1.0, "step": 9, "kind": "goal_changed",
                   "detail": {"from": "A1", "to": "A2"}}
    msg = fs.event_message("r", "delivered", {"detail": {"goal": "A2"}, "extra": 1}, now=1.0)
    assert msg["step"] is None and msg["detail"] == {"goal": "A2", "extra": 1}
    assert fs.event_message("r", "stopped", None, now=1.0)["detail"] == {}


def test_encode_handles_numpy_nan_and_odd_objects():
    text = fs.encode({"a": np.float32(0.5), "b": np.int64(3), "c": np.array([1, 2]), "d": float("nan"),
                      "e": [float("inf"), (1, 2)], "f": {1, 2} - {2}, "g": object, "h": {"n": np.nan}})
    back = json.loads(text)  # strict JSON: no NaN tokens
    assert "NaN" not in text and "Infinity" not in text
    assert back["a"] == 0.5 and back["b"] == 3 and back["c"] == [1, 2] and back["d"] is None
    assert back["e"] == [None, [1, 2]] and back["f"] == [1] and isinstance(back["g"], str)
    assert back["h"] == {"n": None}


json_leaf = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                      st.text(max_size=5))
json_like = st.recursive(json_leaf, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                            st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                         max_leaves=12)


@settings(max_examples=150, deadline=None)
@given(payload=st.dictionaries(st.text(max_size=6), json_like, max_size=5))
def test_encode_never_raises_and_is_strict_json(payload):
    text = fs.encode(fs.envelope("v", payload, now=1.0))
    back = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard constant {c}"))
    assert back["schema"] == 1 and back["vehicle"] == "v"


@pytest.mark.parametrize("data", [b"", b"\xff\xfe", b"not json", b"[1,2]", b"3", b'"s"', b"null"])
def test_decode_rejects_everything_but_objects(data):
    assert fs.decode(data) is None
    assert fs.decode(b'{"a":1}') == {"a": 1}


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "a?b", "#", " a", None, 3])
def test_vehicle_ids_must_be_one_key_chunk(bad):
    with pytest.raises(ValueError):
        fs.check_chunk(bad)


def test_keys_and_split():
    assert fs.key("etgoa", "r1", "telemetry") == "etgoa/r1/telemetry"
    assert fs.split_key("etgoa", "etgoa/r1/event") == ("r1", "event")
    assert fs.split_key("fleet/a", "fleet/a/r1/x/y") == ("r1", "x/y")
    assert fs.split_key("etgoa", "other/r1/event") is None
    assert fs.split_key("etgoa", "etgoa/r1") is None
    assert fs.check_prefix("/fleet/a/") == "fleet/a"
    with pytest.raises(ValueError):
        fs.check_prefix("etgoa/*")


def test_summary_prefers_telemetry_goal_and_takes_label_from_assessment():
    assert fs.summary(None, None) == {"goal": None, "confidence": None, "label": None}
    assert fs.summary(ASSESSMENT, None) == {"goal": "A2", "confidence": 0.83, "label": "likely"}
    assert fs.summary(ASSESSMENT, TELEMETRY) == {"goal": "A2", "confidence": 0.8, "label": "likely"}
    moved = dict(TELEMETRY, goal="A1", confidence=None)
    assert fs.summary(ASSESSMENT, moved) == {"goal": "A1", "confidence": 0.41, "label": "unlikely"}
    assert fs.summary({"chosen": "A9", "goals": "junk"}, {"confidence": "x"}) == \
        {"goal": "A9", "confidence": None, "label": None}
