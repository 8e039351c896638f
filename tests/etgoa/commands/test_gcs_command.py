"""`etgoa gcs` as a real subprocess against real feeds on 127.0.0.1."""
from __future__ import annotations

import io
import json
import signal
import subprocess
import time

from companion.feed import Feed
from etgoa_msgs.zenoh_config import make_config
from etgoa.feed_view import FleetView, Message
from etgoa.gcs_output import Output
from etgoa_msgs.ports import free_tcp_endpoint
from tests.support.feed import (
    ASSESSMENT,
    PYTHON,
    ROOT,
    Gcs,
    telemetry,
    wait_until,
)


def channels(records, vehicle):
    return [r["channel"] for r in records if r["vehicle"] == vehicle]


def publish_until(feeds, gcs_list, condition, timeout=20.0):
    """Publish telemetry from every feed until `condition(records)` holds for every gcs."""
    step = 0
    def done():
        nonlocal step
        step += 1
        for feed in feeds:
            feed.publish_telemetry(telemetry(step))
        return all(condition(g.records()) for g in gcs_list)
    return wait_until(done, timeout, step=0.05)


def test_two_vehicles_side_by_side_in_one_gcs_through_a_router(router):
    """Multi-machine topology: feeds and ground stations are all clients of one router."""
    client = ["--zenoh-connect", router.endpoint]
    everyone = Gcs(*client, "--json", "--duration", "30")
    only_v2 = Gcs(*client, "--json", "--vehicle", "v2", "--duration", "30")
    feeds = [Feed(make_config("client", connect=[router.endpoint]), name) for name in ("v1", "v2")]
    try:
        for feed in feeds:  # before the gcs is up: it learns these from the status queryable
            feed.publish_assessment(ASSESSMENT)
            feed.publish_event("started", {"step": 0})
        def both_seen(records):
            return all({"alive", "status", "telemetry"} <= set(channels(records, v)) for v in ("v1", "v2"))
        assert publish_until(feeds, [everyone], both_seen), (everyone.out[-5:], everyone.err)
        assert publish_until(feeds, [only_v2], lambda rs: {"alive", "status", "telemetry"} <= set(channels(rs, "v2")))
        feeds[0].publish_event("goal_changed", {"step": 99, "from": "A2", "to": "A1"})
        assert wait_until(lambda: any(r["channel"] == "event" for r in everyone.records()), 5)
    finally:
        for feed in feeds:
            feed.close()
    assert wait_until(lambda: sum(r.get("alive") is False for r in everyone.records()) == 2, 5)
    t0 = time.monotonic()
    assert everyone.stop() == 0 and only_v2.stop(sig=signal.SIGINT) == 0  # SIGTERM, Ctrl-C: clean exit
    assert time.monotonic() - t0 < 5
    records = everyone.records()
    assert {r["vehicle"] for r in records} == {"v1", "v2"}
    assert {r["vehicle"] for r in only_v2.records()} == {"v2"}
    for vehicle in ("v1", "v2"):
        mine = [r for r in records if r["vehicle"] == vehicle]
        assert mine[0] == {"key": f"etgoa/{vehicle}/alive", "vehicle": vehicle, "channel": "alive",
                           "received": mine[0]["received"], "alive": True}
        status = next(r for r in mine if r["channel"] == "status")
        assert status["key"] == f"etgoa/{vehicle}/status"
        assert status["payload"]["assessment"]["chosen"] == "A2" and status["payload"]["label"] == "likely"
        assert [e["kind"] for e in status["payload"]["events"]] == ["started"]
        tel = next(r for r in mine if r["channel"] == "telemetry")
        assert tel["key"] == f"etgoa/{vehicle}/telemetry" and tel["payload"]["vehicle"] == vehicle
        assert set(telemetry(0)) <= set(tel["payload"]) and tel["payload"]["schema"] == 1
    event = next(r for r in records if r["channel"] == "event")
    assert event["payload"]["kind"] == "goal_changed" and event["payload"]["detail"] == {"from": "A2", "to": "A1"}
    assert everyone.err == [] and only_v2.err == []


def test_gcs_as_the_router_survives_garbage_and_records_everything(tmp_path, sessions):
    ep = free_tcp_endpoint()
    record = tmp_path / "feed.jsonl"
    gcs = Gcs("--zenoh-listen", ep, "--zenoh-mode", "router", "--json", "--record", str(record), "--duration", "30")
    feed = Feed(make_config("peer", connect=[ep]), "r1")  # dials until the gcs listens
    rogue = sessions(make_config("peer", connect=[ep]))
    try:
        assert publish_until([feed], [gcs], lambda rs: "telemetry" in channels(rs, "r1"))
        for payload in (b"\xff\xfenot json", b"[1, 2, 3]", b"{truncated", b""):
            rogue.put("etgoa/r1/telemetry", payload)
        rogue.put("etgoa/r1/event", "42")
        rogue.put("etgoa/r1/assessment", json.dumps({"goals": "junk", "chosen": 5, "si": [1], "time": "x"}))
        rogue.put("etgoa/r1/telemetry", json.dumps({"confidence": "high", "si": None, "x": {"a": 1}}))
        rogue.put("etgoa/ghost/event", json.dumps({"kind": "delivered"}))  # no schema, no token: still shown
        rogue.put("elsewhere/r1/telemetry", json.dumps({"step": 1}))  # outside the key space
        feed.publish_event("delivered", {"step": 5, "goal": "A2"})
        assert wait_until(lambda: any(r["channel"] == "event" and r["vehicle"] == "r1" for r in gcs.records()), 5)
        assert wait_until(lambda: any(r["vehicle"] == "ghost" for r in gcs.records()), 5)
        assert publish_until([feed], [gcs], lambda rs: rs[-1]["channel"] == "telemetry"
                             and rs[-1]["payload"].get("vehicle") == "r1")
    finally:
        feed.close()
    assert gcs.stop() == 0
    warnings = [line for line in gcs.err if "skipping" in line]
    assert len(warnings) == 2 and gcs.err == warnings  # one line per key that carried garbage
    assert any("etgoa/r1/telemetry" in w for w in warnings) and any("etgoa/r1/event" in w for w in warnings)
    records = gcs.records()
    assert not any(r["key"].startswith("elsewhere/") for r in records)
    odd = [r for r in records if r["channel"] == "assessment"]
    assert odd and odd[0]["payload"]["goals"] == "junk"  # passed through as received, view unharmed
    assert record.read_text().splitlines() == gcs.out  # --record keeps exactly what --json printed


def test_plain_text_view_when_stdout_is_not_a_terminal(router):
    gcs = Gcs("--zenoh-connect", router.endpoint, "--refresh", "0.2", "--duration", "30")
    feed = Feed(make_config("client", connect=[router.endpoint]), "rover9")
    try:
        feed.publish_assessment(ASSESSMENT)
        feed.publish_event("started", {"step": 0})
        def shown():
            feed.publish_telemetry(telemetry(7))
            return any("rover9: yes step 7 goal A2 conf 0.83 likely" in line for line in gcs.out)
        assert wait_until(shown, 20, step=0.1), (gcs.out, gcs.err)
        feed.publish_event("delivered", {"step": 8, "goal": "A2"})
        assert wait_until(lambda: any(" rover9 event " in line and "delivered" in line for line in gcs.out), 5)
    finally:
        feed.close()
    assert gcs.stop() == 0
    text = "\n".join(gcs.out)
    assert "rover9 appeared" in text and "step 0 started" in text  # "started" came from the status reply
    assert 'step 8 delivered {"goal":"A2"}' in text
    assert "goals A1 0.41 unlikely | A2 0.83 likely  -> A2" in text
    assert "\x1b[" not in text  # no terminal control codes in a log


def test_duration_ends_a_gcs_waiting_for_an_absent_router():
    t0 = time.monotonic()
    gcs = Gcs("--zenoh-connect", free_tcp_endpoint(), "--duration", "1.5")
    rc = gcs.proc.wait(timeout=20)
    gcs.stop()
    assert rc == 1 and time.monotonic() - t0 < 10
    assert any("waiting for it" in line for line in gcs.err)


def test_bad_arguments_exit_2():
    gcs = Gcs("--zenoh-listen", "nonsense", "--duration", "1")
    assert gcs.proc.wait(timeout=20) == 2
    gcs.stop()
    assert any("listen/endpoints" in line for line in gcs.err)
    gcs = Gcs("--vehicle", "a/b", "--duration", "1")
    assert gcs.proc.wait(timeout=20) == 2
    gcs.stop()


def test_a_reader_that_leaves_ends_the_gcs_quietly(router):
    """`etgoa gcs --json | head -1`: the pipe closes, the gcs exits 0 without a traceback."""
    proc = subprocess.Popen([PYTHON, "-m", "etgoa.cli", "gcs", "--zenoh-connect", router.endpoint, "--json",
                             "--duration", "30"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    feed = Feed(make_config("client", connect=[router.endpoint]), "r")
    try:
        first = proc.stdout.readline()
        assert json.loads(first)["vehicle"] == "r"
        proc.stdout.close()
        assert wait_until(lambda: feed.publish_telemetry(telemetry(1)) and proc.poll() is not None, 15, step=0.05)
    finally:
        feed.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.wait() == 0
    assert proc.stderr.read() == b""


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_terminal_output_redraws_a_table_only_when_something_changed():
    out = FakeTerminal()
    output = Output(out, as_json=False, record=None, refresh=0.0, describe="zenoh router")
    view = FleetView()
    output.tick(view, 100.0)
    view.fold(Message("etgoa/r1/telemetry", "r1", "telemetry", {"step": 3, "goal": "A2", "confidence": 0.5}))
    output.tick(view, 101.0)
    output.tick(view, 102.0)  # nothing new: no redraw
    frames = out.getvalue().split("\x1b[H\x1b[J")[1:]
    assert len(frames) == 2
    assert "(no vehicle yet)" in frames[0]
    assert frames[1].splitlines()[1].startswith("VEHICLE") and "r1 " in frames[1] and "0.50" in frames[1]
