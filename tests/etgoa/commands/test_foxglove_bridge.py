"""`etgoa foxglove` as a real process between a real zenoh feed and a real WebSocket client
speaking foxglove.websocket.v1: it advertises each vehicle's channels with their JSON Schemas,
and what a subscriber decodes is what the feed published."""
from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import time

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from companion.feed import Feed  # noqa: E402
from etgoa.records import event_log  # noqa: E402
from etgoa_msgs.feed_types import json_schema  # noqa: E402
from etgoa_msgs.ports import free_port  # noqa: E402
from tests.support import ROOT  # noqa: E402
from tests.support.feed import Collector, peer_connecting, peer_listening, telemetry, until_received  # noqa: E402

# foxglove-sdk 0.30 speaks the protocol of foxglove.websocket.v1 under its newer name only
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode: subscription id (u32 LE), log time (u64 LE), payload


def assessment(step: int) -> dict:
    return {"step": step, "trigger": "surprise", "si": {"craters": 0.01, "dust": None}, "evidence": {},
            "goals": [{"name": "A1", "confidence": 0.4, "label": "unlikely", "success_probability": 0.4,
                       "outcomes": {"delivered": {"p": 0.4}}}], "chosen": "A1", "goal_changed": False}


async def _publish(feed: Feed, every_s: float = 0.05) -> None:
    """Both channels at a steady pace (a vehicle's, not a flood) until cancelled."""
    step = 0
    while True:
        step += 1
        feed.publish_telemetry(telemetry(step))
        feed.publish_assessment(assessment(step))
        feed.publish_event("advice", {"step": step, "detail": {"goal": "A1"}})
        await asyncio.sleep(every_s)


async def _client(port: int, feed: Feed, topics: set[str], want: int) -> tuple[dict, dict[str, list[dict]]]:
    """Connect, wait for `topics` to be advertised, subscribe, collect `want` messages per topic,
    while the feed publishes (the bridge makes a channel when its first message arrives)."""
    publisher = asyncio.get_running_loop().create_task(_publish(feed))
    try:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                                      open_timeout=10, max_size=None) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            channels: dict[str, dict] = {}
            got: dict[str, list[dict]] = {t: [] for t in topics}
            ids: dict[int, str] = {}

            async def receive() -> None:
                while not ids or min(len(v) for v in got.values()) < want:
                    raw = await ws.recv()
                    if isinstance(raw, str):
                        op = json.loads(raw)
                        if op.get("op") == "advertise":
                            channels.update({c["topic"]: c for c in op["channels"]})
                        elif op.get("op") == "status" and "Unknown channel ID" in op.get("message", ""):
                            # foxglove-sdk 0.30 may advertise a channel made while the client was
                            # connecting before its session knows it: ask again, as an app would
                            await asyncio.sleep(0.2)
                            unknown = int(op["message"].rsplit(":", 1)[1])
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": i, "channelId": unknown} for i, t in ids.items()
                                if channels[t]["id"] == unknown]}))
                        if not ids and topics <= set(channels):
                            ids.update(enumerate(sorted(topics), 1))
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": i, "channelId": channels[t]["id"]} for i, t in ids.items()]}))
                    elif raw[0] == MESSAGE_DATA:
                        sub, log_ns = struct.unpack_from("<IQ", raw, 1)
                        assert log_ns > 1e18  # the unix time it was received, in ns
                        got[ids[sub]].append(json.loads(raw[13:]))
            try:
                await asyncio.wait_for(receive(), 30)
            except asyncio.TimeoutError:
                pass
            return {t: channels[t] for t in topics if t in channels}, got
    finally:
        publisher.cancel()


def test_a_websocket_client_decodes_the_feed_as_published(endpoint, sessions):
    port = free_port(socket.SOCK_STREAM)
    with Feed(peer_listening(endpoint), "rover1") as feed:
        watch = Collector(sessions(peer_connecting(endpoint)), "etgoa/rover1/**")
        until_received(feed, watch)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop("ZENOH_CONFIG", None)
        proc = subprocess.Popen([sys.executable, "-m", "etgoa.cli", "foxglove", "--zenoh-mode", "peer",
                                 "--zenoh-connect", endpoint, "--port", str(port)], cwd=ROOT, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert f"ws://127.0.0.1:{port}" in proc.stdout.readline()
            topics = {"/rover1/telemetry", "/rover1/assessment", "/rover1/log"}
            channels, got = asyncio.run(_client(port, feed, topics, want=5))
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    for topic, channel in channels.items():
        assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
        if topic.endswith("/log"):  # the events again, as foxglove.Log for the Log panel
            assert channel["schemaName"] == "foxglove.Log" and json.loads(channel["schema"]) == event_log.SCHEMA
        else:
            assert json.loads(channel["schema"]) == json_schema(topic.rsplit("/", 1)[1])
    logs = got.pop("/rover1/log")
    events = {e["step"]: e for e in watch.json("etgoa/rover1/event")}
    assert len(logs) >= 5
    for m in logs:
        step = int(m["message"].split()[1])
        assert m == event_log.event_log("rover1", events[step], 0.0) and m["message"] == f"step {step} advice goal=A1"
    published = {t: {m["seq"]: m for m in watch.json(f"etgoa{t}")} for t in topics - {"/rover1/log"}}
    for topic, messages in got.items():
        assert len(messages) >= 5, (topic, {t: len(v) for t, v in got.items()}, channels)
        for m in messages:  # equal, field for field, to what a zenoh subscriber decoded
            assert m == published[topic][m["seq"]]
