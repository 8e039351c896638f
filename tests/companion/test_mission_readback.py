"""The read-back no step waits for (mission_client.Readback): the download exchange driven by the
messages as they come, its resends and its giving up, and a cancelled read ignoring late answers.
The vehicle is a UDP socket answering as an autopilot does (real sockets on 127.0.0.1)."""
import socket
import time

import pytest

from companion import mission_client as mc
from companion.vehicle_link import VehicleLink
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.ports import free_port


class Vehicle:
    """System 1, component 1: sends what it is told to, reads what the companion sent."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)
        self.peer = ("127.0.0.1", port)
        self.enc = mav.MAVLink(None, 1, 1)
        self.dec = mav.MAVLink(None, 1, 1)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.enc), self.peer)
        self.enc.seq = (self.enc.seq + 1) % 256

    def heard(self, wait: float = 0.3) -> list:
        out, end = [], time.monotonic() + wait
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                break
            out += [m for m in self.dec.parse_buffer(data) or [] if m.get_type() != "HEARTBEAT"]
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def pair():
    port = free_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    vehicle = Vehicle(port)
    vehicle.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3))
    assert link.wait_autopilot(5) == 1
    yield link, vehicle
    vehicle.close()
    link.close()


def _pump(link, rb, until, wait: float = 2.0) -> None:
    end = time.monotonic() + wait
    while not until() and time.monotonic() < end:
        for rec in link.poll(0.05):
            rb.on_message(rec.msg, link.clock())


def test_a_read_back_goes_on_as_the_answers_come_and_acks_the_download(pair):
    link, vehicle = pair
    rb = mc.Readback(link)
    rb.start(link.clock())
    assert [m.get_type() for m in vehicle.heard()] == ["MISSION_REQUEST_LIST"]
    assert rb.active and rb.items is None  # nothing waited for
    vehicle.send(mav.MAVLink_mission_count_message(1, 191, 2, mav.MAV_MISSION_TYPE_MISSION))
    for seq, lat in ((0, 100), (1, 200)):
        _pump(link, rb, lambda: False, 0.2)
        asked = vehicle.heard()
        assert [(m.get_type(), m.seq) for m in asked] == [("MISSION_REQUEST_INT", seq)]
        vehicle.send(mav.MAVLink_mission_item_int_message(1, 191, seq, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_CMD_NAV_WAYPOINT,
                                                          0, 1, 0, 0, 0, 0, lat, 7, 0.0, mav.MAV_MISSION_TYPE_MISSION))
    _pump(link, rb, lambda: rb.items is not None)
    assert [(w.lat, w.lon) for w in rb.items] == [(100 / 1e7, 7 / 1e7), (200 / 1e7, 7 / 1e7)]
    assert not rb.active and rb.error is None
    assert [m.get_type() for m in vehicle.heard()] == ["MISSION_ACK"]


def test_an_unanswered_read_back_is_resent_then_given_up_with_a_reason(pair):
    link, vehicle = pair
    rb = mc.Readback(link)
    t = 1000.0  # the caller's clock: no waiting for real timeouts
    rb.start(t)
    for _ in range(mc.RETRIES + 3):
        t += mc.TIMEOUT_S + 0.01
        rb.poll(t)
    sent = [m.get_type() for m in vehicle.heard()]
    assert sent == ["MISSION_REQUEST_LIST"] * (mc.RETRIES + 1)
    assert not rb.active and rb.items is None
    assert "mission download (count): no answer from system 1 after" in rb.error


def test_a_cancelled_read_back_takes_no_late_answer(pair):
    link, vehicle = pair
    rb = mc.Readback(link)
    rb.start(link.clock())
    rb.cancel()  # our own upload began meanwhile
    vehicle.send(mav.MAVLink_mission_count_message(1, 191, 0, mav.MAV_MISSION_TYPE_MISSION))
    _pump(link, rb, lambda: False, 0.3)
    assert rb.items is None and not rb.active
    assert [m.get_type() for m in vehicle.heard()] == ["MISSION_REQUEST_LIST"]  # no request, no ack after it
