"""SITL + companion (real processes) + a zenoh subscriber + a pymavlink GCS on the SITL's GCS stream.

One lockstep episode of demo.toml, seed 8: the companion starts for A3, is surprised after the
map event, re-targets A1 at step 36 with a low confidence (a WARNING), and delivers at step 75.
Everything the ground stations receive is checked against the in-process run of the same seed.
"""
import json

import pytest

from etgoa_msgs.feed_schema import EVENT_KINDS, TRIGGERS
from companion.live import severity_for
from etgoa.experiments.inprocess_episode import run_episode
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from tests.support.e2e import (
    COMPANION_COMPID,
    free_port,
    free_tcp_endpoint,
    paper_demo,
    peer_connect,
    wait_for,
    watch_listening,
)

pytestmark = pytest.mark.integration
SEED = 8
DEMO = paper_demo()  # the scenario below is the paper's belief and SI (tests/support/e2e.py)
SPEC = load_spec(DEMO)

ASSESSMENT_FIELDS = {"schema", "vehicle", "time", "step", "trigger", "si", "goals", "chosen", "previous",
                     "goal_changed", "rollouts", "rollout_steps", "compute_ms"}
GOAL_FIELDS = {"name", "confidence", "label", "success_probability"}
TELEMETRY_FIELDS = {"schema", "vehicle", "time", "step", "x", "y", "lat", "lon", "craters", "dust", "hits", "si",
                    "mode", "mission_item", "goal", "confidence"}


@pytest.fixture(scope="module")
def reference():
    return run_episode(SPEC, spec_policies(SPEC), "etgoa", SEED)


def test_reports_reach_the_gcs_link_and_the_zenoh_feed(procs, mavgcs, tmp_path, reference):
    onboard, gcs_port, zenoh_ep = free_port(), free_port(), free_tcp_endpoint()
    log = tmp_path / "assessments.jsonl"
    gcs = mavgcs(gcs_port)
    watch = watch_listening(zenoh_ep)  # first: the companion dials it, so it hears the very first message
    companion = procs.companion(DEMO, onboard, "rover1", seed=SEED, log=log, zenoh=peer_connect(zenoh_ep))
    sitl = procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 15, seed=SEED)
    try:
        # the token appears with the companion; the status queryable answers while it runs
        wait_for(lambda: watch.alive("rover1") == ["PUT"], 30, "the companion's liveliness token")
        first = wait_for(lambda: watch.of("rover1", "assessment"), 30, "the first assessment over zenoh")[0]
        status = wait_for(lambda: watch.status("rover1"), 10, "a status reply")
        assert status["vehicle"] == "rover1" and status["schema"] == 1
        assert status["assessment"]["step"] >= first["step"] and status["goal"] in ("A1", "A3")
        assert status["label"] and isinstance(status["events"], list)

        assert companion.wait(60) == 0, companion.output()
        assert "outcome: delivered at A1 after step 75" in companion.output()
        wait_for(lambda: watch.alive("rover1") == ["PUT", "DELETE"], 10, "the token withdrawn at exit")
        watch.ended("rover1")  # (neither the exit nor the token's withdrawal waits for the last messages)
        assert sitl.alive()

        # ---- zenoh: one assessment per in-process assessment, with the documented fields
        expected = [(a.step, a.trigger, SPEC.goals[a.chosen].name) for a in reference.assessments]
        assessments = watch.of("rover1", "assessment")
        assert [(a["step"], a["trigger"], a["chosen"]) for a in assessments] == expected
        for a in assessments:
            assert ASSESSMENT_FIELDS <= a.keys() and a["vehicle"] == "rover1" and a["trigger"] in TRIGGERS
            assert [g["name"] for g in a["goals"]] == ["A1", "A2", "A3"]
            assert all(GOAL_FIELDS <= g.keys() and 0 <= g["success_probability"] <= 1 for g in a["goals"])
            assert a["rollouts"] == SPEC.assessment.rollouts and a["compute_ms"] > 0
            assert set(a["si"]) == {"craters", "dust"}
        # every re-target is reported as one, with the goal it left (seed 8 re-targets at least once)
        changes = [(a.step, SPEC.goals[a.previous].name) for a in reference.assessments
                   if a.previous is not None and a.previous != a.chosen]
        assert changes and [(a["step"], a["previous"]) for a in assessments if a["goal_changed"]] == changes
        assert watch.encodings("rover1", "assessment") == {"application/json"}

        telemetry = watch.of("rover1", "telemetry")
        assert [t["step"] for t in telemetry] == list(range(76))  # every step, in order
        assert all(TELEMETRY_FIELDS <= t.keys() for t in telemetry)
        assert telemetry[40]["goal"] == "A1" and telemetry[40]["mode"] == "AUTO" and telemetry[40]["mission_item"] == 1

        events = watch.of("rover1", "event")
        kinds = [e["kind"] for e in events]
        assert set(kinds) <= set(EVENT_KINDS)
        assert kinds == ["started", "goal_changed", "delivered"]
        assert events[1]["step"] == 36 and events[1]["detail"] == {"from": "A3", "to": "A1"}

        # ---- the JSONL log: one record per assessment, the same as published
        records = [json.loads(line) for line in log.read_text().splitlines()]
        assert [(r["step"], r["trigger"], r["chosen"]) for r in records] == expected
        assert [r["compute_ms"] for r in records] == [a["compute_ms"] for a in assessments]

        # ---- the GCS link: the companion's STATUSTEXT, routed by the vehicle, severity by confidence
        # (its last text, the delivery, goes through the SITL's relay: the companion's exit does not
        # wait for it to reach the GCS)
        wait_for(lambda: (mav.MAV_SEVERITY_INFO, "ETGOA delivered at A1 t=75") in gcs.texts(compid=COMPANION_COMPID),
                 5, "the delivered text on the GCS link")
        texts = gcs.texts(compid=COMPANION_COMPID)
        short = [(sev, t) for sev, t in texts if t.startswith("ETGOA A")]
        assert len(short) == len(expected)
        for (sev, text), a in zip(short, assessments):
            conf = next(g["confidence"] for g in a["goals"] if g["name"] == a["chosen"])
            assert text.startswith(f"ETGOA {a['chosen']} conf {conf:.2f} ") and len(text) <= 50
            assert sev == severity_for(conf)
        assert {sev for sev, _ in short} == {mav.MAV_SEVERITY_INFO, mav.MAV_SEVERITY_WARNING}
        details = [t for _, t in texts if t.startswith("t=")]  # the long reports, sent in chunks
        assert [d.split(":")[0] for d in details] == [f"t={s} {trig}" for s, trig, _ in expected]
        assert all(len(d) > 50 and "1000 rollouts" in d for d in details)
        assert any(m.id and m.chunk_seq == 1 for m in gcs.statustexts(COMPANION_COMPID))
        assert (mav.MAV_SEVERITY_INFO, "ETGOA delivered at A1 t=75") in texts
        assert all(m.get_srcSystem() == 1 for m in gcs.statustexts(COMPANION_COMPID))
    finally:
        watch.close()
