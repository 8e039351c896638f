"""A TCP client that never speaks MAVLink must not hold a `tcpin` link's one slot (real sockets on
127.0.0.1). Before HELLO_S, a silent socket that connected first kept the real vehicle in the
backlog for as long as it stayed open (never heard within the test's 8 s), and one waiting in the
backlog when the vehicle's connection dropped took over the same way (the episode stalled 60 s)."""
import select
import socket
import time

from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.open_link import open_link
from etgoa_msgs.mavlink.stream_links import HELLO_S
from etgoa_msgs.ports import free_port

TCP = socket.SOCK_STREAM
PATIENCE_S = 8.0


def _hb():
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def _until_heard(srv, vehicle, compid: int) -> float | None:
    """Seconds until the server hears `compid`, both ends sending 1 Hz heartbeats as our programs do;
    None when not within PATIENCE_S."""
    t0 = time.monotonic()
    next_hb = t0
    while time.monotonic() - t0 < PATIENCE_S:
        if time.monotonic() >= next_hb:
            vehicle.send(_hb())
            srv.send(_hb())
            next_hb += 1.0
        select.select([srv, vehicle], [], [], 0.05)
        vehicle.receive()
        if any(r.msg.get_srcComponent() == compid for r in srv.receive()):
            return time.monotonic() - t0
    return None


def test_a_silent_client_that_connected_first_is_dropped_and_the_vehicle_takes_the_slot():
    port = free_port(TCP)
    srv = open_link("srv", f"tcpin:127.0.0.1:{port}", 1)
    squatter = socket.create_connection(("127.0.0.1", port))
    srv.receive()  # accepted: it holds the slot
    vehicle = open_link("vehicle", f"tcp:127.0.0.1:{port}", 255, 190)
    try:
        took = _until_heard(srv, vehicle, 190)
        print(f"\ncampaign: tcpin: a silent first client gave way after {took:.1f} s (HELLO_S {HELLO_S} s)")
        assert took is not None and took < HELLO_S + 1.5
        assert srv.stats.silent_drops == 1 and srv.stats.connects == 2
    finally:
        squatter.close()
        srv.close()
        vehicle.close()


def test_a_silent_client_waiting_in_the_backlog_cannot_take_over_when_the_vehicle_reconnects():
    port = free_port(TCP)
    srv = open_link("srv", f"tcpin:127.0.0.1:{port}", 1)
    vehicle = open_link("vehicle", f"tcp:127.0.0.1:{port}", 255, 190)
    squatter = None
    try:
        assert _until_heard(srv, vehicle, 190) is not None
        squatter = socket.create_connection(("127.0.0.1", port))  # waits in the backlog
        vehicle.close()  # the vehicle's connection drops; the squatter is next in line
        vehicle = open_link("vehicle", f"tcp:127.0.0.1:{port}", 255, 191)
        took = _until_heard(srv, vehicle, 191)
        print(f"\ncampaign: tcpin: the reconnecting vehicle was heard {took:.1f} s after a backlog squatter took over")
        assert took is not None and took < HELLO_S + 1.5
        assert srv.stats.silent_drops == 1
    finally:
        if squatter is not None:
            squatter.close()
        srv.close()
        vehicle.close()


def test_a_talking_client_keeps_the_slot_past_the_deadline():
    port = free_port(TCP)
    srv = open_link("srv", f"tcpin:127.0.0.1:{port}", 1)
    vehicle = open_link("vehicle", f"tcp:127.0.0.1:{port}", 255, 190)
    try:
        assert _until_heard(srv, vehicle, 190) is not None
        end = time.monotonic() + HELLO_S + 1
        while time.monotonic() < end:
            assert _until_heard(srv, vehicle, 190) is not None
        assert srv.stats.silent_drops == 0 and srv.stats.connects == 1
    finally:
        srv.close()
        vehicle.close()
