"""End-to-end helpers: real `etgoa sitl` / `etgoa companion` / `etgoa gcs` processes on 127.0.0.1.

Every test gets fresh ports; every process is started through `Procs` and killed at teardown
whatever happened. Zenoh sessions have multicast scouting off and explicit tcp/127.0.0.1
endpoints (etgoa_msgs.zenoh_config.make_config). The ground station on the SITL's GCS stream
is plain pymavlink (`mavutil`, ardupilotmega dialect), as any standard GCS would be: it does
not know the etgoa dialect, so it sees exactly what a real one sees.
"""
from __future__ import annotations

import atexit
import functools
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import zenoh  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from etgoa.processes import children, cmdline, running  # noqa: F401  (the tests import them from here)
from etgoa_msgs.zenoh_config import make_config
from etgoa_msgs.ports import free_port, free_tcp_endpoint  # noqa: E402
from tests.support import DEMO, DYNAMIC, PYTHON, ROOT  # noqa: E402

COMPANION_COMPID = 191
AUTO = 10
END_KINDS = ("delivered", "broken", "stopped")  # the events that end an episode (companion.live.actions.finish)


def wait_for(predicate, timeout: float, what: str, step: float = 0.02):
    """Poll `predicate` until it returns something truthy (returned); AssertionError after `timeout`."""
    end = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(step)


def with_spec_changes(src: Path, dst: Path, **assessment) -> Path:
    """Copy a spec with [assessment] keys replaced (the SITL reads the file, so it lives in tmp_path)."""
    lines = src.read_text().splitlines()
    out, section = [], None
    for line in lines:
        stripped = line.strip()
        if stripped.startswith("["):
            section = stripped
        key = stripped.split("=", 1)[0].strip() if "=" in stripped else None
        if section == "[assessment]" and key in assessment:
            line = f"{key} = {json.dumps(assessment[key])}"
        out.append(line)
    dst.write_text("\n".join(out) + "\n")
    return dst


# ---------------------------------------------------------------------------- processes

ROUTER_CODE = """
import signal, sys, threading
from etgoa_msgs.zenoh_config import make_config, open_session
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
session = open_session(make_config("router", listen=[sys.argv[1]]))
print("router listening on", sys.argv[1], flush=True)
stop.wait()
session.close()
"""


def tcp_open(endpoint: str) -> bool:
    """True when something accepts TCP connections at `tcp/HOST:PORT`."""
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    try:
        with socket.create_connection((host, int(port)), timeout=0.5):
            return True
    except OSError:
        return False


class Proc:
    """One child process; output to a file in the test's tmp dir (shown when a test fails)."""

    def __init__(self, name: str, cmd: list[str], out: Path):
        self.name, self.cmd, self.path = name, cmd, out
        self.out = open(out, "w")
        env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
        env.pop("ZENOH_CONFIG", None)
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=self.out, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.pid = self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        if not self.out.closed:
            self.out.flush()
        return self.path.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL: the process gets no chance to clean up (a crash)."""
        if self.alive():
            self.proc.kill()
        self.proc.wait(10)

    def stop(self, grace: float = 5.0) -> int:
        """SIGTERM, then SIGKILL after `grace` seconds; returns the exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        rc = self.proc.wait(10)
        self.out.close()
        return rc

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout)

    def cpu_seconds(self) -> float:
        """user + system CPU time so far, from /proc/<pid>/stat."""
        fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Procs:
    """Starts the etgoa commands of one test; `close()` stops every one of them."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.started: list[Proc] = []

    def start(self, name: str, *args: str) -> Proc:
        p = Proc(name, [PYTHON, "-m", "etgoa.cli", *map(str, args)], self.tmp / f"{name}-{len(self.started)}.out")
        self.started.append(p)
        return p

    def python(self, name: str, code: str, *args: str) -> Proc:
        p = Proc(name, [PYTHON, "-c", code, *map(str, args)], self.tmp / f"{name}-{len(self.started)}.out")
        self.started.append(p)
        return p

    def router(self, endpoint: str) -> Proc:
        """A zenoh router in its own process (a Python session in mode "router", as on another machine)."""
        return self.python("router", ROUTER_CODE, endpoint)

    def sitl(self, spec: Path, companion_port: int, gcs_port: int, *args, sysid: int = 1, seed: int = 0,
             name: str = "sitl") -> Proc:
        return self.start(name, "sitl", spec, "--companion", f"udpout:127.0.0.1:{companion_port}",
                          "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--sysid", sysid, "--seed", seed, *args)

    def companion(self, spec: Path, port: int, vehicle_id: str, *args, seed: int = 0, log: Path | None = None,
                  zenoh: tuple = (), name: str = "companion") -> Proc:
        extra = ["--log", log] if log else []
        return self.start(name, "companion", spec, "--connect", f"udpin:127.0.0.1:{port}", "--vehicle-id",
                          vehicle_id, "--seed", seed, *zenoh, *extra, *args)

    def close(self) -> None:
        for p in reversed(self.started):
            try:
                p.stop(grace=3.0)
            except Exception:
                pass

    def outputs(self) -> str:
        return "\n".join(f"----- {p.name} (pid {p.pid}, rc {p.proc.poll()}): {' '.join(p.cmd[2:])}\n"
                         f"{p.output()[-3000:]}" for p in self.started)


# ---------------------------------------------------------------------------- the GCS side

@dataclass
class Received:
    t: float  # time.monotonic() at arrival
    msg: object


class MavGcs:
    """A pymavlink ground station listening where the SITL sends its GCS stream (udpin)."""

    def __init__(self, port: int):
        self.port = port
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="ardupilotmega")
        self.messages: list[Received] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"gcs-{port}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.1)
            except Exception:  # a datagram pymavlink cannot take: skip it, as a GCS would
                continue
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with self._lock:
                self.messages.append(Received(time.monotonic(), m))

    def of(self, mtype: str, since: float = 0.0, **src) -> list:
        """Messages of `mtype` received after monotonic time `since` (optionally from srcSystem/srcComponent)."""
        with self._lock:
            items = list(self.messages)
        out = []
        for r in items:
            m = r.msg
            if r.t < since or m.get_type() != mtype:
                continue
            if "sysid" in src and m.get_srcSystem() != src["sysid"]:
                continue
            if "compid" in src and m.get_srcComponent() != src["compid"]:
                continue
            out.append(m)
        return out

    def statustexts(self, compid: int | None = None, since: float = 0.0) -> list:
        return self.of("STATUSTEXT", since, **({} if compid is None else {"compid": compid}))

    def texts(self, compid: int | None = None, since: float = 0.0) -> list[tuple[int, str]]:
        """(severity, text) per STATUSTEXT, MAVLink 2 chunks (same id, by chunk_seq) joined into one text."""
        out: list = []
        groups: dict = {}
        for m in self.statustexts(compid, since):
            text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
            text = text.rstrip("\x00")
            tid = getattr(m, "id", 0)
            if not tid:
                out.append((m.severity, text))
                continue
            key = (m.get_srcSystem(), m.get_srcComponent(), tid)
            if key not in groups:
                groups[key] = (len(out), m.severity, {})
                out.append(None)
            groups[key][2][m.chunk_seq] = text
        for index, severity, parts in groups.values():
            out[index] = (severity, "".join(parts[k] for k in sorted(parts)))
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()


# ---------------------------------------------------------------------------- the zenoh side

class FeedWatch:
    """A zenoh session subscribed to `<prefix>/**` and to the liveliness tokens, keeping (arrival, key, kind, json)."""

    def __init__(self, config: zenoh.Config, prefix: str = "etgoa"):
        self.session = zenoh.open(config)
        self.prefix = prefix
        self.samples: list[tuple[float, str, str, dict | None, str]] = []
        self._lock = threading.Lock()
        self._subs = [self.session.declare_subscriber(f"{prefix}/**", self._on),
                      self.session.liveliness().declare_subscriber(f"{prefix}/*/alive", self._on, history=True)]

    def _on(self, sample: zenoh.Sample) -> None:
        kind = "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"
        data = sample.payload.to_bytes()
        try:
            payload = json.loads(data) if data else None
        except ValueError:
            payload = None
        with self._lock:
            self.samples.append((time.monotonic(), str(sample.key_expr), kind, payload, str(sample.encoding)))

    def of(self, vehicle: str, leaf: str, since: float = 0.0) -> list[dict]:
        key = f"{self.prefix}/{vehicle}/{leaf}"
        with self._lock:
            return [p for t, k, kind, p, _ in self.samples if k == key and kind == "PUT" and t >= since and p]

    def events(self, vehicle: str, kind: str | None = None, since: float = 0.0) -> list[dict]:
        return [e for e in self.of(vehicle, "event", since) if kind is None or e.get("kind") == kind]

    def ended(self, vehicle: str, since: float = 0.0, timeout: float = 5.0) -> dict:
        """The first episode end (delivered, broken, stopped) arrived since `since`, once its step's
        telemetry, published after it, is in too.

        A companion's exit waits for neither to arrive (nor does its token's withdrawal vouch for
        them: zenoh sends declarations at its Control priority, ahead of queued data, and this
        watch hears tokens on a thread of their own), so a test reading the feed after the
        process has ended waits here first."""
        end = wait_for(lambda: next((e for e in self.of(vehicle, "event", since) if e.get("kind") in END_KINDS),
                                    None), timeout, f"{vehicle}'s episode end on the feed")
        wait_for(lambda: any(t["step"] == end["step"] for t in self.of(vehicle, "telemetry", since)), timeout,
                 f"{vehicle}'s telemetry of step {end['step']}")
        return end

    def arrivals(self, vehicle: str, leaf: str) -> list[tuple[float, dict]]:
        key = f"{self.prefix}/{vehicle}/{leaf}"
        with self._lock:
            return [(t, p) for t, k, kind, p, _ in self.samples if k == key and kind == "PUT" and p]

    def encodings(self, vehicle: str, leaf: str) -> set[str]:
        key = f"{self.prefix}/{vehicle}/{leaf}"
        with self._lock:
            return {e for _, k, kind, _, e in self.samples if k == key and kind == "PUT"}

    def alive(self, vehicle: str) -> list[str]:
        """PUT / DELETE transitions of the vehicle's liveliness token, in order."""
        key = f"{self.prefix}/{vehicle}/alive"
        with self._lock:
            return [kind for _, k, kind, _, _ in self.samples if k == key]

    def status(self, vehicle: str, timeout: float = 3.0) -> dict | None:
        replies = [r.ok for r in self.session.get(f"{self.prefix}/{vehicle}/status", timeout=timeout) if r.ok]
        return json.loads(replies[0].payload.to_bytes()) if replies else None

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self.session.close()


def peer_listen(endpoint: str) -> tuple[str, ...]:
    """Companion flags: a zenoh peer listening on `endpoint` (the subscriber connects to it)."""
    return ("--zenoh-mode", "peer", "--zenoh-listen", endpoint)


def peer_connect(endpoint: str) -> tuple[str, ...]:
    """Companion flags: a zenoh peer dialling `endpoint`. With the subscriber already listening
    there, the connection is up when the companion's session opens, so no message is missed."""
    return ("--zenoh-mode", "peer", "--zenoh-connect", endpoint)


def client_of(endpoint: str) -> tuple[str, ...]:
    return ("--zenoh-mode", "client", "--zenoh-connect", endpoint)


def watch_peer(endpoint: str) -> FeedWatch:
    return FeedWatch(make_config("peer", connect=[endpoint]))


def watch_listening(endpoint: str) -> FeedWatch:
    return FeedWatch(make_config("peer", listen=[endpoint]))


def watch_client(endpoint: str) -> FeedWatch:
    return FeedWatch(make_config("client", connect=[endpoint]))


__all__ = ["AUTO", "COMPANION_COMPID", "DEMO", "DYNAMIC", "FeedWatch", "MavGcs", "Proc", "Procs", "free_tcp_endpoint",
           "free_port", "tcp_open", "peer_listen", "peer_connect", "client_of", "watch_listening", "wait_for", "watch_peer", "watch_client", "with_spec_changes"]


# ---------------------------------------------------------------------------- a vehicle that dies mid-upload

class SilentOnUpload:
    """A minimal autopilot on UDP (system 1, component 1, the etgoa dialect): 1 Hz heartbeats and
    a lockstep ETGOA_SENSOR frame of step 0 every 0.2 s, until the companion starts a mission
    upload (MISSION_COUNT). Then it goes silent for good, as a vehicle that died mid-transaction."""

    def __init__(self, companion_port: int):
        from etgoa_msgs.mavlink import etgoa as mav

        self.mav = mav
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.peer = ("127.0.0.1", companion_port)
        self.encoder = mav.MAVLink(None, 1, 1)
        self.decoder = mav.MAVLink(None, 1, 1)
        self.decoder.robust_parsing = True
        self.last_heartbeat = 0.0  # monotonic time of the last heartbeat sent
        self.silent_at: float | None = None
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _send(self, msg) -> None:
        try:
            self.sock.sendto(msg.pack(self.encoder), self.peer)
        except OSError:
            pass
        self.encoder.seq = (self.encoder.seq + 1) % 256

    def _run(self) -> None:
        mav = self.mav
        next_hb = next_frame = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.silent_at is None:
                if now >= next_hb:
                    self._send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                             mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4,
                                                             mav.MAV_STATE_STANDBY, 3))
                    self.last_heartbeat, next_hb = now, now + 1.0
                if now >= next_frame:
                    ms = int((now - self._t0) * 1000)
                    self._send(mav.MAVLink_etgoa_sensor_message(ms, 0, 10.0, 10.0, 0, 0, 0, 0,
                                                                mav.ETGOA_SENSOR_FLAGS_LOCKSTEP, -1))
                    next_frame = now + 0.2
            try:
                data, _ = self.sock.recvfrom(65535)
            except (socket.timeout, OSError):
                continue
            for m in self.decoder.parse_buffer(data) or []:
                if m.get_type() == "MISSION_COUNT" and self.silent_at is None:
                    self.silent_at = time.monotonic()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()


# ---------------------------------------------------------------------------- the paper's demo

@functools.cache
def paper_demo() -> Path:
    """demo.toml with the paper's agent: belief certain, per-step SI on the marginal predictive, trigger si.

    The scenario tests (seed 8: A3, re-target A1 at step 36 with a WARNING, delivered at step 75)
    were written against it; the defaults have moved on (a probabilistic belief), and these tests
    are about the link, not the belief. Written once per session into a temporary directory that
    is removed at exit (the SITL reads the file too).
    """
    folder = Path(tempfile.mkdtemp(prefix="etgoa-paper-demo-"))
    atexit.register(shutil.rmtree, folder, True)
    text = Path(DEMO).read_text().replace(
        "[assessment]", '[belief]\nkind = "certain"\n\n[assessment]\npredictive = "marginal"\ntrigger = "si"', 1)
    path = folder / "demo.toml"
    path.write_text(text)
    return path

