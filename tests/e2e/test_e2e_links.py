"""Links as users write them: a lockstep episode over UDP (either side listening), TCP (either side the
server) and a serial line (a socat pty pair) equals the in-process episode; a taken port is refused."""
import socket
import time
import subprocess
import sys

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support import DEMO, ROOT
from tests.support.links import PtyPair, run_linked_episode, sitl_process

pytestmark = pytest.mark.integration
SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps", "goals_chosen", "goals_per_step")
TCP = socket.SOCK_STREAM


@pytest.fixture(scope="module")
def demo():
    spec = load_spec(DEMO)
    pol = spec_policies(spec)
    # seed 8 re-targets A3 -> A1 at step 36: a mission upload mid-episode crosses the link
    ref = {}
    for seed in (0, 8):
        r = run_episode(spec, pol, "etgoa", seed)
        ref[seed] = dict(r.summary(), goals_chosen=[spec.goals[a.chosen].name for a in r.assessments],
                         goals_per_step=r.goals_per_step)
    return spec, pol, ref


def _same(got, want):
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}


def _both_ways(p):
    return {  # name: (companion URL, SITL --companion URL, companion opens first?)
        "udp-sitl-listens": (f"udpout:127.0.0.1:{p}", f"udpin:127.0.0.1:{p}", False),
        "mavsdk-udp-spelling": (f"udp://127.0.0.1:{p}", f"udpout://127.0.0.1:{p}", True),
        "tcp-sitl-server": (f"tcp:127.0.0.1:{p}", f"tcpin:127.0.0.1:{p}", True),  # the client retries until it is up
        "tcp-companion-server": (f"tcpin:127.0.0.1:{p}", f"tcp://127.0.0.1:{p}", True),
    }


@pytest.mark.parametrize("case", list(_both_ways(0)))
def test_a_lockstep_episode_over_each_transport_equals_the_in_process_one(demo, case):
    spec, pol, ref = demo
    kind = TCP if case.startswith("tcp") else socket.SOCK_DGRAM
    comp_url, sitl_url, first = _both_ways(free_port(kind))[case]
    for seed in (0, 8):
        got = run_linked_episode(spec, pol, "etgoa", seed, comp_url, ["--companion", sitl_url, "--gcs", "none"],
                                 companion_first=first)
        _same(got, ref[seed])


@pytest.mark.parametrize("case", ["tcp-sitl-server", "tcp-companion-server"])
def test_a_silent_client_on_the_tcp_server_first_does_not_keep_the_episode_from_its_vehicle(demo, case):
    """Whichever end is the `tcpin` server (the SITL process, or the companion), a client that connected
    first and never speaks is dropped after HELLO_S and the real peer gets the episode, unchanged."""
    spec, pol, ref = demo
    comp_url, sitl_url, _ = _both_ways(free_port(TCP))[case]
    port = int(comp_url.rsplit(":", 1)[1])
    squatters = []

    def squat():
        deadline = time.monotonic() + 10
        while True:
            try:
                squatters.append(socket.create_connection(("127.0.0.1", port), timeout=1))
                return
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
    try:
        got = run_linked_episode(spec, pol, "etgoa", 8, comp_url, ["--companion", sitl_url, "--gcs", "none"],
                                 companion_first=case == "tcp-companion-server", between=squat)
        _same(got, ref[8])
        assert len(squatters) == 1
        squatters[0].settimeout(2)
        try:  # what the server sent it before hanging up is still buffered: read to the end
            while squatters[0].recv(65536):
                pass
            hung_up = True
        except OSError:  # a reset is a hang-up too; a timeout is not
            hung_up = not isinstance(sys.exc_info()[1], socket.timeout)
        assert hung_up, "the server still holds the silent client's connection"
    finally:
        for s in squatters:
            s.close()


def test_a_serial_line_carries_heartbeats_missions_and_the_episode(demo, tmp_path):
    spec, pol, ref = demo
    pty = PtyPair(tmp_path)
    try:
        # the companion on one end of the line, the SITL's onboard link on the other (pymavlink's spelling
        # on one side, MAVSDK's on the other); seed 8 uploads a new mission at step 36
        got = run_linked_episode(spec, pol, "etgoa", 8, f"{pty.a},115200",
                                 ["--companion", f"serial://{pty.b}:115200", "--gcs", "none"])
        _same(got, ref[8])
        assert got["goals_chosen"][0] != got["goals_chosen"][-1]  # (re-targeted: a second mission went over)
    finally:
        pty.close()


def test_pymavlink_hears_the_sitl_heartbeat_on_a_serial_line(tmp_path):
    from pymavlink import mavutil

    pty = PtyPair(tmp_path)
    proc = sitl_process(DEMO, "--companion", f"{pty.b},57600", "--gcs", "none")
    try:
        m = mavutil.mavlink_connection(pty.a, baud=57600)
        hb = m.wait_heartbeat(timeout=20)
        assert hb is not None and hb.get_srcSystem() == 1 and hb.type == mavutil.mavlink.MAV_TYPE_GROUND_ROVER
        m.close()
    finally:
        proc.terminate()
        proc.wait(10)
        pty.close()


def _companion(*args, timeout=30):
    return subprocess.run([sys.executable, "-m", "etgoa.cli", "companion", str(DEMO), "--no-feed", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False)


@pytest.mark.parametrize("kind,scheme", [(socket.SOCK_DGRAM, "udpin"), (TCP, "tcpin")])
def test_a_port_already_taken_is_a_one_line_error_and_exit_2(kind, scheme):
    holder = socket.socket(socket.AF_INET, kind)
    holder.bind(("127.0.0.1", 0))
    if kind == TCP:
        holder.listen(1)
    port = holder.getsockname()[1]
    try:
        r = _companion("--connect", f"{scheme}:127.0.0.1:{port}", "--wait", "1")
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f"--connect {scheme}:127.0.0.1:{port}" in lines[0] and "in use" in lines[0], lines
        s = subprocess.run([sys.executable, "-m", "sitl_sim", str(DEMO), "--gcs", "none", "--companion", "none",
                            "--out", f"{scheme}:127.0.0.1:{port}"], cwd=ROOT, capture_output=True, text=True,
                           timeout=30, check=False)
        assert s.returncode == 2 and s.stderr.strip().count("\n") == 0 and "--out" in s.stderr \
            and "in use" in s.stderr, s.stderr
    finally:
        holder.close()


def test_a_url_no_transport_knows_is_a_one_line_error_naming_the_flag():
    r = _companion("--connect", "http://127.0.0.1:5760", "--wait", "1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--connect http://127.0.0.1:5760" in r.stderr
    assert "tcp:HOST:PORT" in r.stderr  # it says what would have been accepted
