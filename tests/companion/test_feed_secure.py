"""The secured feed deployment (docs/feed.md "Security"): TLS, user/password, and access control per vehicle.

A real router session from router.json5, real client sessions from the users' files, and
a real `etgoa gcs --zenoh-config gcs.json5` process, all on 127.0.0.1 (certificates made
with openssl in the test).
"""
from __future__ import annotations

import json
import shutil
import threading

import pytest
import zenoh

from companion.feed import Feed
from etgoa_msgs.zenoh_config import make_config
from etgoa_msgs.ports import free_tcp_endpoint
from tests.support.feed import Gcs, telemetry, wait_until
from tests.support.zenoh_secure import client, write_deployment

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")]
PASSWORDS = {"rover1": "rover1-secret", "rover2": "rover2-secret", "gcs": "gcs-secret"}


@pytest.fixture
def deployment(tmp_path):
    endpoint = free_tcp_endpoint().replace("tcp/", "tls/")
    paths = write_deployment(tmp_path, endpoint, ["rover1", "rover2"], PASSWORDS)
    opened = [zenoh.open(zenoh.Config.from_file(paths["router"]))]

    def session(user):
        opened.append(zenoh.open(zenoh.Config.from_file(paths[user])))
        return opened[-1]
    yield endpoint, paths, session
    for s in reversed(opened):
        s.close()


class Seen:
    def __init__(self, session, key, liveliness=False):
        self.items, self._lock = [], threading.Lock()
        api = session.liveliness() if liveliness else session
        self.sub = api.declare_subscriber(key, self._on, **({"history": True} if liveliness else {}))

    def _on(self, sample):
        with self._lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))

    def keys(self):
        with self._lock:
            return [k for k, _ in self.items]

    def payloads(self):
        with self._lock:
            return [p for _, p in self.items]


def test_only_authenticated_tls_clients_get_in(deployment):
    endpoint, paths, session = deployment
    session("gcs")  # the right user and password over TLS: in
    for user, password in ((None, None), ("gcs", "wrong"), ("intruder", "x")):
        with pytest.raises(zenoh.ZError):
            zenoh.open(zenoh.Config.from_json5(json.dumps(client(endpoint, paths["ca"], user, password))))
    plain = make_config("client", connect=[endpoint.replace("tls/", "tcp/")])  # no TLS at all
    with pytest.raises(zenoh.ZError):
        zenoh.open(plain)


def test_only_a_vehicles_companion_publishes_under_its_key(deployment):
    _, _, session = deployment
    gcs, watcher, rover1 = session("gcs"), session("gcs"), session("rover1")
    data, alive = Seen(watcher, "etgoa/**"), Seen(watcher, "etgoa/*/alive", liveliness=True)
    status = rover1.declare_queryable("etgoa/rover1/status", lambda q: q.reply("etgoa/rover1/status", b"{}"))
    assert wait_until(lambda: rover1.put("etgoa/rover1/telemetry", b"warmup") or data.keys(), 10)
    # the ground station and another vehicle try to speak for rover1 (and rover2)
    gcs.put("etgoa/rover1/telemetry", b"forged by gcs")
    gcs.put("etgoa/rover1/assessment", b"forged by gcs")
    gcs_token = gcs.liveliness().declare_token("etgoa/rover2/alive")
    rover1.put("etgoa/rover2/telemetry", b"forged by rover1")
    rover1_token_for_2 = rover1.liveliness().declare_token("etgoa/rover2/alive")
    # what is allowed still works: rover1's token and status reach the ground station
    token = rover1.liveliness().declare_token("etgoa/rover1/alive")
    replies = [r.ok.payload.to_bytes() for r in gcs.get("etgoa/rover1/status", timeout=3) if r.ok is not None]
    assert replies == [b"{}"]
    rover1.put("etgoa/rover1/telemetry", b"marker")
    assert wait_until(lambda: b"marker" in data.payloads(), 5)
    assert wait_until(lambda: "etgoa/rover1/alive" in alive.keys(), 5)
    assert not [p for p in data.payloads() if p.startswith(b"forged")]
    assert "etgoa/rover2/alive" not in alive.keys()
    for entity in (token, rover1_token_for_2, gcs_token, status, data.sub, alive.sub):
        entity.undeclare()


def test_etgoa_gcs_watches_a_companion_through_the_secured_router(deployment):
    _, paths, _ = deployment
    feed = Feed(make_config(None, None, None, base_file=paths["rover1"]), "rover1")
    gcs = Gcs("--zenoh-config", paths["gcs"], "--json", "--duration", "60")
    try:
        step = [0]

        def seen():
            step[0] += 1
            feed.publish_telemetry(telemetry(step[0]))
            return {"alive", "telemetry"} <= {r["channel"] for r in gcs.records() if r["vehicle"] == "rover1"}
        assert wait_until(seen, 20, step=0.1), (gcs.out[-3:], gcs.err[-5:])
    finally:
        feed.close()
        gcs.stop()
