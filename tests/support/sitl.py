"""Test harness: start `python -m sitl_sim` as a real process on loopback ports, talk to it.

`Client` is a deliberately small pymavlink client (a UDP socket plus the dialect's MAVLink
parser, not the vehicle's own link code) that listens where the SITL sends (`udpin`, as
QGroundControl does) and answers the address the vehicle sends from.
"""
from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from etgoa_msgs.mavlink import etgoa as mav  # noqa: E402
from tests.support import DEMO  # noqa: E402
from tests.support import ROOT as REPO  # noqa: E402

KEY_HEX = "42" * 32


class Client:
    def __init__(self, port: int | None = None, sysid: int = 255, compid: int = 190, key: bytes | None = None,
                 link_id: int = 7):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port or 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)  # lockstep at full speed is bursty
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mav.MAVLink(None, sysid, compid)
        self.mav.robust_parsing = True
        if key:
            from etgoa_msgs.mavlink.signing import timestamp_now
            s = self.mav.signing
            s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, link_id, timestamp_now()
        self.peer = None
        self.history: list = []  # every message received, in order
        self.pending: dict = {}  # type -> deque of (arrival index, msg) not yet consumed by wait()
        self.drop = lambda msg: False  # test hook: pretend this incoming message was lost

    def close(self) -> None:
        self.sock.close()

    # -- receiving
    def pump(self, timeout: float) -> int:
        """Wait up to `timeout` for datagrams, parse all that are there; return how many messages."""
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        if not r:
            return 0
        n = 0
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return n
            self.peer = addr
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA" or self.drop(m):
                    continue
                self.pending.setdefault(m.get_type(), deque()).append((len(self.history), m))
                self.history.append(m)
                n += 1

    def wait(self, mtype, cond=lambda m: True, timeout: float = 5.0):
        """The next message of `mtype` (a name or a set of names) satisfying cond.

        Messages of those types before it are consumed; other types stay pending, so an
        answer that overtook the one being waited for is still there for the next wait.
        """
        types = {mtype} if isinstance(mtype, str) else set(mtype)
        end = time.monotonic() + timeout
        while True:
            while True:
                heads = [(self.pending[t][0][0], t) for t in types if self.pending.get(t)]
                if not heads:
                    break
                _, t = min(heads)
                _, m = self.pending[t].popleft()
                if cond(m):
                    return m
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {sorted(types)} within {timeout} s")
            self.pump(min(left, 0.2))

    def collect(self, seconds: float) -> list:
        """Everything that arrives during `seconds` (consumed); what queued up before is dropped."""
        while self.pump(0.0):
            pass
        self.flush()
        start = len(self.history)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.pump(max(0.0, end - time.monotonic()))
        self.flush()
        return self.history[start:]

    def flush(self) -> None:
        self.pending = {}

    def drain(self, quiet: float = 0.1) -> list:
        """Receive until nothing arrived for `quiet` seconds; return the whole history."""
        while self.pump(quiet):
            pass
        return self.history

    def texts(self) -> list[str]:
        return [m.text for m in self.drain() if m.get_type() == "STATUSTEXT"]

    # -- sending
    def send(self, msg) -> None:
        assert self.peer is not None, "no datagram from the vehicle yet"
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.peer)

    def heartbeat(self):
        self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    # -- protocol helpers
    def command(self, cmd: int, *params, target=(1, 1), timeout: float = 3.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mav.MAVLink_command_long_message(target[0], target[1], cmd, 0, *p))
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout)

    def command_int(self, cmd: int, frame: int, p1=0, p2=0, p3=0, p4=0, x=0, y=0, z=0.0, target=(1, 1)):
        self.send(mav.MAVLink_command_int_message(target[0], target[1], frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd)

    def set_mode(self, mode: int):
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def arm(self, on: bool = True):
        return self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if on else 0.0)

    def param_set(self, name: str, value: float, ptype=mav.MAV_PARAM_TYPE_REAL32, target=(1, 1)):
        self.send(mav.MAVLink_param_set_message(target[0], target[1], name.encode(), value, ptype))
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name)

    def param_get(self, name: str, target=(1, 1)):
        self.send(mav.MAVLink_param_request_read_message(target[0], target[1], name.encode(), -1))
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name)

    def upload(self, items, target=(1, 1), timeout: float = 10.0, drop_requests=()):
        """Upload MISSION_ITEM_INT items (seq 0 = home); answer each request; return the final ACK.

        drop_requests: request seqs whose *first* arrival is ignored, as if lost on the way.
        """
        dropped = set()
        self.send(mav.MAVLink_mission_count_message(target[0], target[1], len(items), 0))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.wait({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, timeout=end - time.monotonic())
            if m.get_type() == "MISSION_ACK":
                return m
            if m.seq in drop_requests and m.seq not in dropped:
                dropped.add(m.seq)
                continue
            self.send(items[m.seq])
        raise AssertionError("upload did not finish")

    def download(self, target=(1, 1)):
        self.send(mav.MAVLink_mission_request_list_message(target[0], target[1], 0))
        n = self.wait("MISSION_COUNT").count
        items = []
        for seq in range(n):
            self.send(mav.MAVLink_mission_request_int_message(target[0], target[1], seq, 0))
            items.append(self.wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
        self.send(mav.MAVLink_mission_ack_message(target[0], target[1], mav.MAV_MISSION_ACCEPTED, 0))
        return items


def waypoint(seq: int, lat_e7: int, lon_e7: int, target=(1, 1), cmd=mav.MAV_CMD_NAV_WAYPOINT,
             frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    return mav.MAVLink_mission_item_int_message(target[0], target[1], seq, frame, cmd, 0, 1, 0, 0, 0, 0,
                                                lat_e7, lon_e7, 0.0, 0)


class Sitl:
    """One SITL process with a GCS client and a companion client listening for it."""

    def __init__(self, tmp: Path, spec=DEMO, *args, sysid: int = 1, key: bytes | None = None,
                 companion_key: bytes | None = None, gcs_port: int | None = None):
        # gcs_port: a third-party GCS (MAVSDK, MAVProxy) listens there instead of our client
        self.gcs = Client(key=key) if gcs_port is None else None
        gcs_port = gcs_port or self.gcs.port
        self.companion = Client(sysid=sysid, compid=191, key=companion_key if companion_key is not None else key,
                                link_id=9)
        self.sysid = sysid
        self.out_path = tmp / f"sitl{sysid}-{gcs_port}.out"
        self.out = open(self.out_path, "w")
        env = dict(os.environ, MAVLINK20="1")
        env.pop("PYTHONDONTWRITEBYTECODE", None)  # let the 2 MB generated dialect be compiled once
        cmd = [sys.executable, "-m", "sitl_sim", str(spec), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
               "--companion", f"udpout:127.0.0.1:{self.companion.port}", "--sysid", str(sysid), *map(str, args)]
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=self.out, stderr=subprocess.STDOUT)

    def ready(self, timeout: float = 20.0) -> "Sitl":
        """Both clients have a heartbeat (so they know where to answer)."""
        for c in self.clients:
            c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == self.sysid, timeout)
            c.heartbeat()
        return self

    @property
    def clients(self) -> list:
        return [c for c in (self.gcs, self.companion) if c is not None]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        """What the process printed (stdout and stderr), so far or in all once stopped."""
        return self.out_path.read_text()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        for c in self.clients:
            c.close()
        if not self.out.closed:
            self.out.close()


def goal_e7(spec, goal_index: int) -> tuple[int, int]:
    from mission_specs.model.geo import GridFrame

    g = spec.goals[goal_index]
    return GridFrame.from_spec(spec).cell_to_e7(g.x, g.y)


class Frame(tuple):
    """(step, x, y, craters, dust, hits, flags, goal, detections): one step's telemetry, no timestamps."""


def run_lockstep(client: Client, max_steps: int, stop=lambda frame: False, target=(1, 1), timeout: float = 10.0,
                 lose_ack=lambda step: False):
    """Play the companion's part of lockstep: take each step's frame and detections, ack it.

    Returns the frames in step order. A republished frame of the step just acknowledged
    means our ack was lost: it is acknowledged again. A frame whose detections went missing
    is completed by the republish. lose_ack(step) -> True pretends an ack got lost.
    """
    frames = []
    last = -1

    def ack(step):
        if not lose_ack(step):
            client.send(mav.MAVLink_etgoa_step_ack_message(target[0], target[1], step))

    while len(frames) < max_steps:
        s = client.wait("ETGOA_SENSOR", lambda m: m.step >= last, timeout)
        if s.step == last:
            ack(last)
            continue
        dets = {}
        try:
            while sum(len(v) for v in dets.values()) < s.n_detections:
                d = client.wait("ETGOA_DETECTIONS", lambda m, st=s.step: m.step == st, 0.5)
                dets[d.first] = tuple(zip(d.kind[:d.count], d.x[:d.count], d.y[:d.count], d.radius[:d.count]))
        except AssertionError:
            continue  # some went missing: wait for the vehicle to publish the step again
        hazards = tuple(h for k in sorted(dets) for h in dets[k])
        frame = Frame((s.step, round(s.x, 4), round(s.y, 4), s.craters, s.dust, s.hits, s.flags, s.goal, hazards))
        frames.append(frame)
        last = s.step
        ack(s.step)
        if s.flags & mav.ETGOA_SENSOR_FLAGS_EPISODE_OVER or stop(frame):
            break
    return frames
