"""Link health counts any authentic frame of the vehicle's autopilot, with a configurable timeout (fake clock, real socket)."""
import socket
import subprocess

import pytest

from companion.vehicle_link import VehicleLink
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink import signing
from etgoa_msgs.ports import free_port
from tests.support import DEMO, PYTHON, ROOT


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


@pytest.fixture
def rig():
    clock, port = Clock(), free_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}", clock=clock, link_timeout=2.0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = {1: mav.MAVLink(None, 1, 1), 191: mav.MAVLink(None, 1, 191)}

    def send(msg, comp=1):
        tx.sendto(msg.pack(enc[comp]), ("127.0.0.1", port))
        for _ in range(20):  # the datagram is in the socket buffer: poll until it is read
            if link.poll(0.05):
                return
        raise AssertionError("datagram not received")
    yield clock, link, send
    tx.close()
    link.close()


def heartbeat():
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3)


def sensor():
    return mav.MAVLink_etgoa_sensor_message(5, 1, 1.0, 1.0, 0, 0, 0, 0, 0, 0)


def test_an_unsigned_frame_in_the_autopilots_name_keeps_no_signed_link_alive():
    key, clock, port = bytes(range(32)), Clock(), free_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}", signing_key=key, clock=clock, link_timeout=2.0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    signed, unsigned = mav.MAVLink(None, 1, 1), mav.MAVLink(None, 1, 1)
    signed.signing.secret_key, signed.signing.sign_outgoing = key, True
    signed.signing.timestamp = signing.timestamp_now() + 1000  # newer than the link's start

    def send(msg, enc):
        tx.sendto(msg.pack(enc), ("127.0.0.1", port))
        for _ in range(20):
            got = link.poll(0.05)
            if got:
                return got
        raise AssertionError("datagram not received")
    try:
        assert [r.authentic for r in send(heartbeat(), signed)] == [True]
        assert link.healthy()
        clock.t += 2.1
        radio = mav.MAVLink_radio_status_message(200, 190, 100, 10, 8, 0, 0)  # the one type allowed unsigned
        assert [r.authentic for r in send(radio, unsigned)] == [False]
        assert link.lost()  # it claims (1, 1) but proves nothing
    finally:
        tx.close()
        link.close()


def test_any_autopilot_frame_keeps_the_link_alive_not_only_heartbeats(rig):
    clock, link, send = rig
    send(sensor())
    assert not link.healthy() and not link.lost()  # nothing counts before the vehicle's first heartbeat
    send(heartbeat())
    clock.t += 1.9
    send(sensor())  # a frame, no heartbeat: still alive
    clock.t += 1.9
    assert link.healthy() and not link.lost()
    send(sensor(), comp=191)  # another component of the system is not the vehicle
    clock.t += 0.2
    assert link.lost() and not link.healthy() and link.silent_for() == pytest.approx(2.1)
    send(sensor())
    assert link.healthy()


@pytest.mark.parametrize("value", ["0", "nan", "-1", "1e9"])
def test_a_bad_link_timeout_is_refused_at_once(value):
    out = subprocess.run([PYTHON, "-m", "etgoa.cli", "companion", str(DEMO), "--no-feed", "--link-timeout", value,
                          "--connect", f"udpin:127.0.0.1:{free_port()}"], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "--link-timeout" in out.stderr
