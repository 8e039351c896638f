"""companion.feed.Feed over real zenoh sessions on 127.0.0.1 (peer to peer)."""
from __future__ import annotations

import json
import logging
import subprocess
import time

import zenoh

from companion.feed import Feed
from etgoa_msgs.zenoh_config import embedded_router, make_config
from etgoa_msgs.ports import free_tcp_endpoint
from tests.support.feed import (
    ASSESSMENT,
    PYTHON,
    ROOT,
    Collector,
    peer_connecting,
    peer_listening,
    telemetry,
    until_received,
    wait_until,
)


def test_assessment_telemetry_event_arrive_with_documented_fields(endpoint, sessions):
    with Feed(peer_listening(endpoint), "rover1") as feed:
        assert feed.keys == {"assessment": "etgoa/rover1/assessment", "telemetry": "etgoa/rover1/telemetry",
                             "event": "etgoa/rover1/event", "mission": "etgoa/rover1/mission",
                             "belief": "etgoa/rover1/belief", "status": "etgoa/rover1/status",
                             "alive": "etgoa/rover1/alive"}
        sub = sessions(peer_connecting(endpoint))
        got = Collector(sub, "etgoa/rover1/**")
        sent = until_received(feed, got)
        before = time.time()
        assert feed.publish_assessment(ASSESSMENT)
        assert feed.publish_telemetry(telemetry(1))
        assert feed.publish_event("goal_changed", {"step": 1, "from": "A1", "to": "A2"})
        assert wait_until(lambda: got.json(feed.keys["event"]))
    (assessment,) = got.json("etgoa/rover1/assessment")
    assert assessment["schema"] == 1 and assessment["vehicle"] == "rover1"
    assert before <= assessment["time"] <= time.time()
    assert {k: assessment[k] for k in ASSESSMENT} == ASSESSMENT and assessment["seq"] == 1
    tel = got.json("etgoa/rover1/telemetry")[-1]
    assert tel == {"schema": 1, "vehicle": "rover1", "time": tel["time"], "seq": sent + 1, **telemetry(1)}
    (event,) = got.json("etgoa/rover1/event")
    assert event == {"schema": 1, "vehicle": "rover1", "time": event["time"], "seq": 1, "step": 1,
                     "kind": "goal_changed", "detail": {"from": "A1", "to": "A2"}}
    assert {enc for _, _, _, enc in got.samples} == {"application/json"}


def test_messages_keep_publication_order_across_keys(endpoint, sessions):
    """One priority for all keys: what arrives arrives in publication order, and each channel's
    seq counts what was sent (a burst may lose messages to congestion, never reorder them)."""
    with Feed(peer_listening(endpoint), "r") as feed:
        got = Collector(sessions(peer_connecting(endpoint)), "etgoa/r/**")
        until_received(feed, got)
        expected = []
        for step in range(200):
            feed.publish_telemetry({"step": step})
            expected.append(("telemetry", step))
            if step % 3 == 0:
                feed.publish_event("started", {"step": step})
                expected.append(("event", step))
            if step % 7 == 0:
                feed.publish_assessment({"step": step})
                expected.append(("assessment", step))
        def last_arrived():
            feed.publish_event("stopped", {"step": 1000})
            return any(m.get("kind") == "stopped" for m in got.json("etgoa/r/event"))
        assert wait_until(last_arrived, 10, step=0.1)
    seen = [(k.rsplit("/", 1)[1], json.loads(p)) for k, _, p, _ in got.samples]
    seen = [(channel, msg) for channel, msg in seen if 0 <= msg["step"] < 1000]
    order = [expected.index((channel, msg["step"])) for channel, msg in seen]
    assert order == sorted(order) and len(set(order)) == len(order)
    assert len(order) >= 0.9 * len(expected)  # a burst is batched, not dropped (see docs/feed.md, QoS)
    for channel in ("telemetry", "event", "assessment"):
        seqs = [msg["seq"] for c, msg in seen if c == channel]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_status_answers_a_late_joiner_with_the_latest_state(endpoint, sessions):
    with Feed(peer_listening(endpoint), "rover1", events_kept=5) as feed:
        feed.set_info(spec="demo.toml", strategy="etgoa")
        feed.publish_assessment(ASSESSMENT)
        for step in range(1, 4):
            feed.publish_telemetry(telemetry(step))
        for step in range(8):
            feed.publish_event("goal_changed", {"step": step})
        feed.publish_telemetry(telemetry(4, goal="A1", confidence=None))  # now heading for A1
        late = sessions(peer_connecting(endpoint))
        replies = []
        assert wait_until(lambda: replies.extend(r.ok for r in late.get("etgoa/*/status", timeout=2) if r.ok)
                          or replies, 6, step=0.1)
    reply = replies[0]
    assert str(reply.key_expr) == "etgoa/rover1/status" and str(reply.encoding) == "application/json"
    status = json.loads(reply.payload.to_bytes())
    assert status["schema"] == 1 and status["vehicle"] == "rover1"
    assert (status["goal"], status["confidence"], status["label"]) == ("A1", 0.41, "unlikely")
    assert status["info"] == {"spec": "demo.toml", "strategy": "etgoa"}
    assert {k: status["assessment"][k] for k in ASSESSMENT} == ASSESSMENT
    assert status["telemetry"]["step"] == 4 and status["telemetry"]["goal"] == "A1"
    assert [e["step"] for e in status["events"]] == [3, 4, 5, 6, 7]
    assert status["counts"]["telemetry"] == 4 and status["counts"]["event"] == 8


def test_liveliness_token_follows_the_feed(endpoint, sessions):
    watcher = sessions(peer_listening(endpoint))
    alive = Collector(watcher, "etgoa/*/alive", liveliness=True)
    feed = Feed(peer_connecting(endpoint), "rover7")
    assert wait_until(lambda: alive.kinds("etgoa/rover7/alive") == ["PUT"])
    feed.close()
    assert wait_until(lambda: alive.kinds("etgoa/rover7/alive") == ["PUT", "DELETE"], 3)
    feed.close()  # idempotent
    assert not feed.publish_telemetry({"step": 1})


def test_feed_on_a_shared_session_withdraws_its_token_and_leaves_the_session_open(endpoint, sessions):
    shared = sessions(peer_listening(endpoint))
    alive = Collector(sessions(peer_connecting(endpoint)), "**", liveliness=True)
    with Feed(shared, "a"), Feed(shared, "b", prefix="fleet/site1"):
        assert wait_until(lambda: set(k for k, *_ in alive.samples) == {"etgoa/a/alive", "fleet/site1/b/alive"})
    assert wait_until(lambda: len(alive.samples) == 4)
    assert not shared.is_closed()
    shared.put("still/open", "yes")


def test_token_disappears_when_the_process_holding_the_feed_is_killed(endpoint, sessions):
    watcher = sessions(peer_listening(endpoint))
    alive = Collector(watcher, "etgoa/*/alive", liveliness=True)
    code = ("import sys, time\n"
            "from companion.feed import Feed\nfrom etgoa_msgs.zenoh_config import make_config\n"
            f"feed = Feed(make_config('peer', connect=[{endpoint!r}]), 'doomed')\n"
            "print('ready', flush=True)\n"
            "while True:\n    feed.publish_telemetry({'step': 0}); time.sleep(0.05)\n")
    proc = subprocess.Popen([PYTHON, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert wait_until(lambda: alive.kinds("etgoa/doomed/alive") == ["PUT"], 10)
        proc.kill()
        killed = time.monotonic()
        assert wait_until(lambda: alive.kinds("etgoa/doomed/alive") == ["PUT", "DELETE"], 5)
        assert time.monotonic() - killed < 4.0  # at most the 3 s lease, usually at once (the socket closes)
    finally:
        proc.kill()
        proc.wait()


def test_publishing_never_raises_when_the_transport_breaks(endpoint, sessions, caplog):
    shared = zenoh.open(peer_listening(endpoint))
    feed = Feed(shared, "r")
    assert feed.publish_telemetry({"step": 0})
    shared.close()  # the transport is gone under the feed
    with caplog.at_level(logging.WARNING, logger="etgoa.feed"):
        results = [feed.publish_telemetry({"step": s}) for s in range(1, 6)]
        results.append(feed.publish_event("broken", {"step": 6}))
        results.append(feed.publish_assessment({"step": 6, "chosen": "A1"}))
    assert results == [False] * 7
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 3  # once per channel, not once per message
    assert feed.failures == {"assessment": 1, "telemetry": 5, "event": 1}
    status = feed.status()  # the state still moves on for the next status reply
    assert status["telemetry"]["step"] == 5 and status["goal"] == "A1" and status["events"][0]["kind"] == "broken"
    feed.close()


def test_a_client_feed_started_before_its_router_connects_when_the_router_comes(sessions, caplog):
    ep = free_tcp_endpoint()
    with caplog.at_level(logging.WARNING, logger="etgoa.feed"):
        feed = Feed(make_config("client", connect=[ep]), "early", retry_s=0.2)
    try:
        assert not feed.connected and len(caplog.records) == 1
        assert feed.publish_telemetry({"step": 1}) is False  # kept for status, not raised
        feed.publish_event("started", {"step": 1})
        with embedded_router(ep) as router:
            assert wait_until(lambda: feed.connected, 5)
            got = Collector(sessions(router.client_config()), "etgoa/early/**")
            until_received(feed, got)
            status = [json.loads(r.ok.payload.to_bytes()) for r in router.session.get("etgoa/early/status", timeout=2)
                      if r.ok]
            assert status and [e["kind"] for e in status[0]["events"]] == ["started"]
    finally:
        feed.close()


def test_a_program_that_forgets_close_still_exits_and_withdraws_its_token(endpoint, sessions):
    watcher = sessions(peer_listening(endpoint))
    alive = Collector(watcher, "etgoa/*/alive", liveliness=True)
    code = ("from companion.feed import Feed\nfrom etgoa_msgs.zenoh_config import make_config, free_tcp_endpoint\n"
            f"feed = Feed(make_config('peer', connect=[{endpoint!r}]), 'careless')\n"
            "waiting = Feed(make_config('client', connect=[free_tcp_endpoint()]), 'early', retry_s=0.1)\n"
            "import time; time.sleep(1.0); feed.publish_telemetry({'step': 1})\n")  # and no close()
    proc = subprocess.run([PYTHON, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    assert wait_until(lambda: alive.kinds("etgoa/careless/alive") == ["PUT", "DELETE"], 5)
