"""The multi-machine topology: a router-mode session, the feed and the ground side as its clients."""
from __future__ import annotations

import json

from companion.feed import Feed
from etgoa_msgs.zenoh_config import make_config
from tests.support.feed import (
    ASSESSMENT,
    Collector,
    telemetry,
    until_received,
    wait_until,
)


def test_feed_queryable_and_liveliness_through_a_router(router, sessions):
    ground = sessions(make_config("client", connect=[router.endpoint]))
    alive = Collector(ground, "etgoa/*/alive", liveliness=True)
    got = Collector(ground, "etgoa/**")
    feed = Feed(make_config("client", connect=[router.endpoint]), "rover1")
    try:
        assert feed.connected
        assert wait_until(lambda: alive.kinds("etgoa/rover1/alive") == ["PUT"])
        until_received(feed, got)
        feed.publish_assessment(ASSESSMENT)
        feed.publish_telemetry(telemetry(3))
        feed.publish_event("delivered", {"step": 3, "goal": "A2"})
        assert wait_until(lambda: got.json("etgoa/rover1/event"))
        assert got.json("etgoa/rover1/assessment")[0]["chosen"] == "A2"
        assert got.json("etgoa/rover1/telemetry")[-1]["step"] == 3
        # the client is not connected to the feed at all: the router answers for it
        assert ground.info.peers_zid() == [] and len(ground.info.routers_zid()) == 1
        replies = [r.ok for r in ground.get("etgoa/rover1/status", timeout=3) if r.ok]
        status = json.loads(replies[0].payload.to_bytes())
        assert status["telemetry"]["step"] == 3 and status["events"][-1]["detail"] == {"goal": "A2"}
        assert (status["goal"], status["label"]) == ("A2", "likely")
        # (a fresh client: with zenoh 1.10 a liveliness get from a client that already has a
        # liveliness subscriber can come back empty through a router; the gcs asks first)
        fresh = sessions(make_config("client", connect=[router.endpoint]))
        tokens = [str(r.ok.key_expr) for r in fresh.liveliness().get("etgoa/**", timeout=3) if r.ok]
        assert tokens == ["etgoa/rover1/alive"]
    finally:
        feed.close()
    assert wait_until(lambda: alive.kinds("etgoa/rover1/alive") == ["PUT", "DELETE"])
