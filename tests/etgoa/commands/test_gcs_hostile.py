"""A hostile feed: `etgoa gcs` survives any payload, prints strict JSON only, and keeps a bounded table.

The fuzzer is a real zenoh session putting hypothesis-drawn payloads (huge integers,
non-finite numbers, absurd times, wrong types, garbage bytes), declaring liveliness tokens
and answering status queries, to a running `etgoa gcs --json` process. A few dozen examples
in the suite; ETGOA_CAMPAIGN=1 runs 1000.
"""
from __future__ import annotations

import json
import os
import threading

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import make_config
from etgoa.feed_values import MAX_GOALS_SHOWN, MAX_TEXT
from etgoa.feed_view import MAX_VEHICLES, FleetView, Message
from tests.support.feed import Gcs, wait_until

EXAMPLES = 1000 if os.environ.get("ETGOA_CAMPAIGN") == "1" else 40
HUGE = 10 ** 400


def strict(line: str):
    def refuse(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(line, parse_constant=refuse)


# ---- the view alone -------------------------------------------------------------------------

def test_the_view_takes_the_payloads_that_killed_it():
    view = FleetView()
    hostile = [("telemetry", {"time": 1.0, "step": 1, "goal": "A1", "confidence": HUGE, "x": HUGE, "y": -HUGE}),
               ("assessment", {"time": HUGE, "chosen": "A1", "compute_ms": 1e300,
                               "goals": [{"name": "A1", "confidence": float("nan")}] * 500}),
               ("event", {"time": 1e300, "kind": "delivered", "step": 3}),
               ("event", {"time": -1e18, "kind": "broken", "step": HUGE}),
               ("event", {"time": float("inf"), "kind": {"x": [1] * 10_000}}),
               ("status", {"events": [{"time": HUGE}, {"time": "soon"}], "goal": "A1", "confidence": 7})]
    for channel, payload in hostile:
        view.fold(Message(f"etgoa/rover1/{channel}", "rover1", channel, payload, received=1.0))
    text = "\n".join(view.lines()) + view.table()
    assert view.errors == 0 and "--:--:--" in text and "conf -" in text
    assert max(len(line) for line in view.lines()) < 2000
    # the --json line of a payload carrying NaN and infinities (an in-process fold can hold them)
    assert strict(fs.encode(Message("k", "v", "telemetry", {"a": float("nan"), "b": [float("inf")]}).to_json()))


@pytest.mark.parametrize("evidence", ["20", [1.0] * 100_000, 7, None, [{"craters": 1.0}]])
def test_evidence_that_is_not_an_object_is_dropped(evidence):
    view = FleetView()
    view.fold(Message("etgoa/rover1/mission", "rover1", "mission",
                      {"trigger": "evidence", "si_threshold": {"craters": 0.05}}, received=1.0))
    view.fold(Message("etgoa/rover1/telemetry", "rover1", "telemetry",
                      {"time": 1.0, "step": 1, "si": {"craters": 0.5}, "evidence": evidence}, received=1.0))
    assert view.errors == 0 and view.vehicles["rover1"].evidence == {}
    text = " ".join(view.table(100).split())
    assert "re-assesses when the evidence against the prediction reaches 20" in text


def test_evidence_levels_are_bounded_and_only_finite_non_negative_numbers_shown():
    view = FleetView()
    levels = {"craters": float("nan"), "dust": None, "a": "3.2", "b": {"x": [1] * 1000}, "c": -1.0,
              "d": float("inf"), "e": HUGE, "f": True, "g": 2.5, "k" * 5000: 4.0,
              **{f"m{i}": 1.0 for i in range(5000)}}
    view.fold(Message("etgoa/rover1/mission", "rover1", "mission",
                      {"trigger": "evidence", "si_threshold": {"craters": 0.05}}, received=1.0))
    view.fold(Message("etgoa/rover1/telemetry", "rover1", "telemetry",
                      {"time": 1.0, "step": 1, "si": {"craters": 0.5}, "evidence": levels}, received=1.0))
    kept = view.vehicles["rover1"].evidence
    assert view.errors == 0 and len(kept) == MAX_GOALS_SHOWN and max(len(k) for k in kept) <= MAX_TEXT
    assert {k: v for k, v in kept.items() if v is not None} == {"g": 2.5, "k" * MAX_TEXT: 4.0, "m0": 1.0, "m1": 1.0}
    for width in (40, 120):
        table = view.table(width)
        assert max(len(line) for line in table.splitlines()) <= width
    text = "\n".join(view.lines())
    assert "craters -, dust -, a -" in text and "g 2.5" in text and "m11" not in text
    assert max(len(line) for line in view.lines()) < 2000


def test_the_vehicle_table_is_bounded_and_the_gone_go_first():
    view = FleetView()
    view.fold(Message("etgoa/old/alive", "old", fs.ALIVE, alive=False, received=5.0))
    view.fold(Message("etgoa/quiet/alive", "quiet", fs.ALIVE, alive=True, received=1.0))
    for i in range(MAX_VEHICLES - 2):
        view.fold(Message(f"etgoa/v{i}/telemetry", f"v{i}", "telemetry", {"step": i}, received=10.0 + i))
    assert len(view.vehicles) == MAX_VEHICLES
    view.fold(Message("etgoa/new/telemetry", "new", "telemetry", {"step": 0}, received=100.0))
    assert "old" not in view.vehicles and "quiet" in view.vehicles  # gone before silent
    view.fold(Message("etgoa/new2/telemetry", "new2", "telemetry", {"step": 0}, received=101.0))
    assert "quiet" not in view.vehicles  # then the longest silent
    for i in range(5000):
        view.fold(Message(f"etgoa/x{i}/event", f"x{i}", "event", {"kind": "k"}, received=200.0 + i))
    assert len(view.vehicles) == MAX_VEHICLES and view.evicted == 2 + 5000
    assert not view.fold(Message("k", "v" * 65, "telemetry", {"step": 1}))  # ids are bounded too


# ---- the process, fuzzed over zenoh ---------------------------------------------------------

numbers = st.one_of(st.integers(), st.sampled_from([HUGE, -HUGE, 1e300, -1e18, 1e308, -0.0]),
                    st.floats(allow_nan=True, allow_infinity=True))
leaves = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=20))
values = st.recursive(leaves, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                      st.dictionaries(st.text(max_size=6), inner, max_size=4)),
                      max_leaves=12)
FIELDS = ("time", "confidence", "step", "x", "y", "goal", "chosen", "label", "si", "kind", "detail", "seq",
          "vehicle", "mode", "mission_item", "hits", "craters", "compute_ms", "rollouts", "trigger",
          "evidence", "si_threshold")
goals = st.lists(st.fixed_dictionaries({"name": st.one_of(st.sampled_from(["A1", "A2"]), values),
                                        "confidence": numbers, "label": values}), max_size=4)
payloads = st.dictionaries(st.sampled_from(FIELDS), values, max_size=8).flatmap(
    lambda d: st.one_of(st.just(d), goals.map(lambda g: {**d, "goals": g})))
statuses = st.fixed_dictionaries({}, optional={"assessment": payloads, "telemetry": payloads,
                                               "events": st.lists(payloads, max_size=3), "goal": values,
                                               "confidence": numbers})
VEHICLES = st.one_of(st.sampled_from(["rover1", "rover2"]), st.from_regex(r"[a-z0-9_-]{1,12}", fullmatch=True),
                     st.just("v" * 200))
CHANNELS = st.sampled_from(["assessment", "telemetry", "event", "mission", "belief", "other", "status"])


def raw(value) -> bytes:
    return json.dumps(value, allow_nan=True).encode()  # NaN, Infinity and 401-digit integers on the wire


KILLERS = [("telemetry", raw({"goal": "A1", "confidence": HUGE})), ("assessment", raw({"time": HUGE})),
           ("event", raw({"time": 1e300, "kind": "x"})), ("event", raw({"time": -1e18, "kind": "y"})),
           ("telemetry", raw({"x": float("nan"), "y": float("inf")}))]


@pytest.mark.integration
def test_gcs_survives_a_hostile_feed_and_prints_strict_json(endpoint):
    gcs = Gcs("--json", "--zenoh-listen", endpoint, "--duration", "600")
    session = zenoh.open(make_config("peer", connect=[endpoint]))  # a peer re-dials until gcs listens
    status = {"reply": raw({"goal": "A1"})}
    lock = threading.Lock()

    def answer(query):  # the status queryable of every vehicle, answering what the fuzzer drew last
        with lock:
            reply = status["reply"]
        query.reply(str(query.key_expr), reply)
    queryable = session.declare_queryable("etgoa/*/status", answer)
    tokens = []
    put = dict(congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        assert wait_until(lambda: session.put("etgoa/ready/telemetry", raw({"step": 0}), **put) or any(
            '"ready"' in line for line in gcs.out), 20, step=0.2), gcs.err

        @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=EXAMPLES < 1000,
                  suppress_health_check=list(HealthCheck))
        @given(vehicle=VEHICLES, channel=CHANNELS, body=st.one_of(payloads.map(raw), st.binary(max_size=40)),
               reply=statuses.map(raw), token=st.booleans())
        def hostile(vehicle, channel, body, reply, token):
            with lock:
                status["reply"] = reply
            session.put(f"etgoa/{vehicle}/{channel}", body, **put)
            if token and len(tokens) < 50:  # a peer claiming a vehicle's liveliness (and answering its status)
                tokens.append(session.liveliness().declare_token(f"etgoa/{vehicle}/alive"))
        for channel, body in KILLERS:  # what the adversarial trial found, then what hypothesis draws
            session.put(f"etgoa/rover1/{channel}", body, **put)
        hostile()
        session.put("etgoa/sentinel/telemetry", raw({"step": 1}), **put)
        assert wait_until(lambda: any('"sentinel"' in line for line in gcs.out), 30), (gcs.out[-3:], gcs.err[-5:])
        assert gcs.proc.poll() is None, gcs.err[-10:]
        lines = list(gcs.out)
        for line in lines:
            strict(line)
        assert len(lines) > EXAMPLES // 4
        assert not [e for e in gcs.err if "Traceback" in e]
    finally:
        for t in tokens:
            t.undeclare()
        queryable.undeclare()
        session.close()
        rc = gcs.stop()
    assert rc == 0
