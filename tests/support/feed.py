"""Helpers for the zenoh feed tests: real sessions on 127.0.0.1, free ports, multicast off."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

import pytest
import zenoh

from companion.feed import Feed
from etgoa_msgs.zenoh_config import embedded_router, make_config
from etgoa_msgs.ports import free_tcp_endpoint
from tests.support import PYTHON, ROOT


def wait_until(predicate, timeout: float = 5.0, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


ASSESSMENT = {"step": 0, "trigger": "initial", "si": {"craters": None, "dust": None},
              "goals": [{"name": "A1", "confidence": 0.41, "label": "unlikely", "success_probability": 0.41,
                         "outcomes": {"delivered": {"p": 0.41}, "crater_hits": {"mean": 1.2}}},
                        {"name": "A2", "confidence": 0.83, "label": "likely", "success_probability": 0.83,
                         "outcomes": {"delivered": {"p": 0.83}, "crater_hits": {"mean": 0.1}}}],
              "chosen": "A2", "goal_changed": False, "rollouts": 1000, "compute_ms": 35.2}


def telemetry(step: int, **extra) -> dict:
    return {"step": step, "x": step, "y": 2, "lat": 0.0001 * step, "lon": 0.0002, "craters": 0, "dust": 1,
            "hits": 0, "si": {"craters": 0.01, "dust": 0.2}, "mode": "AUTO", "mission_item": 1,
            "goal": "A2", "confidence": 0.83, **extra}


def until_received(feed: Feed, collector: Collector, timeout: float = 5.0) -> int:
    """Publish telemetry until the subscriber sees one (the link comes up asynchronously)."""
    step = 0
    def seen():
        nonlocal step
        step += 1
        feed.publish_telemetry(telemetry(-step))
        return bool(collector.json(feed.keys["telemetry"]))
    assert wait_until(seen, timeout, step=0.05), "the subscriber never heard the feed"
    return step


class Collector:
    """A subscriber (or liveliness subscriber) that keeps what it receives."""

    def __init__(self, session: zenoh.Session, key_expr: str, *, liveliness: bool = False):
        self.samples: list[tuple[str, str, bytes, str]] = []  # (key, kind, payload, encoding)
        self._lock = threading.Lock()
        if liveliness:
            self.sub = session.liveliness().declare_subscriber(key_expr, self._on, history=True)
        else:
            self.sub = session.declare_subscriber(key_expr, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(sample.key_expr), "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE", sample.payload.to_bytes(),
                                 str(sample.encoding)))

    def json(self, key: str | None = None) -> list[dict]:
        with self._lock:
            return [json.loads(p) for k, kind, p, _ in self.samples if kind == "PUT" and (key is None or k == key)]

    def kinds(self, key: str) -> list[str]:
        with self._lock:
            return [kind for k, kind, _, _ in self.samples if k == key]


@pytest.fixture
def endpoint() -> str:
    return free_tcp_endpoint()


@pytest.fixture
def router():
    with embedded_router() as r:
        yield r


@pytest.fixture
def sessions():
    """Open sessions through `open_(config)`; all closed at teardown (before interpreter exit)."""
    opened: list[zenoh.Session] = []

    def open_(config: zenoh.Config) -> zenoh.Session:
        session = zenoh.open(config)
        opened.append(session)
        return session
    yield open_
    for session in reversed(opened):
        session.close()


def peer_listening(endpoint: str) -> zenoh.Config:
    return make_config("peer", listen=[endpoint])


def peer_connecting(endpoint: str) -> zenoh.Config:
    return make_config("peer", connect=[endpoint])


class Gcs:
    """`etgoa gcs ...` as a real subprocess; stdout/stderr lines collected by reader threads."""

    def __init__(self, *args: str):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop("ZENOH_CONFIG", None)
        self.proc = subprocess.Popen([PYTHON, "-m", "etgoa.cli", "gcs", *args], cwd=ROOT, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.out: list[str] = []
        self.err: list[str] = []
        self._threads = [threading.Thread(target=self._read, args=(self.proc.stdout, self.out), daemon=True),
                         threading.Thread(target=self._read, args=(self.proc.stderr, self.err), daemon=True)]
        for t in self._threads:
            t.start()

    @staticmethod
    def _read(stream, sink: list[str]) -> None:
        for line in stream:
            sink.append(line.rstrip("\n"))

    def records(self) -> list[dict]:
        return [json.loads(line) for line in list(self.out)]

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        for t in self._threads:
            t.join(timeout=2)
        return rc
