"""The link layer on its own: every URL spelling, datagram and stream framing, TCP's one client at a time,
reconnects, and signing verified on a TCP link exactly as on UDP (real sockets on 127.0.0.1)."""
import itertools
import select
import socket
import time

import pytest

from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink import signing
from etgoa_msgs.mavlink.links import Endpoint, LinkOpenError, UdpLink, parse_url
from etgoa_msgs.mavlink.open_link import open_link
from etgoa_msgs.mavlink.stream_links import StreamFramer
from etgoa_msgs.ports import free_port

TCP = socket.SOCK_STREAM


@pytest.mark.parametrize("url,want", [
    ("udpin:127.0.0.1:14540", ("udpin", "127.0.0.1", 14540)),
    ("udp:127.0.0.1:14540", ("udpin", "127.0.0.1", 14540)),
    ("127.0.0.1:14550", ("udpin", "127.0.0.1", 14550)),
    ("udp://:14540", ("udpin", "0.0.0.0", 14540)),  # MAVSDK: listen on every interface
    ("udpin://0.0.0.0:14540", ("udpin", "0.0.0.0", 14540)),
    ("udpout:10.0.0.2:14550", ("udpout", "10.0.0.2", 14550)),
    ("udpout://10.0.0.2:14550", ("udpout", "10.0.0.2", 14550)),
    ("tcp:127.0.0.1:5760", ("tcp", "127.0.0.1", 5760)),
    ("tcp://127.0.0.1:5760", ("tcp", "127.0.0.1", 5760)),
    ("tcpout://127.0.0.1:5760", ("tcp", "127.0.0.1", 5760)),
    ("tcpin:0.0.0.0:5760", ("tcpin", "0.0.0.0", 5760)),
    ("tcpin://:5760", ("tcpin", "0.0.0.0", 5760)),
    ("/dev/ttyACM0,57600", ("serial", "/dev/ttyACM0", 57600)),
    ("/dev/ttyACM0", ("serial", "/dev/ttyACM0", 57600)),
    ("serial:/dev/ttyUSB0:921600", ("serial", "/dev/ttyUSB0", 921600)),
    ("serial:///dev/ttyUSB0:921600", ("serial", "/dev/ttyUSB0", 921600)),
    ("COM3,115200", ("serial", "COM3", 115200)),
])
def test_every_spelling_users_write(url, want):
    assert parse_url(url) == Endpoint(*want)


@pytest.mark.parametrize("bad", ["", "foo", "http://h:1", "udpout:127.0.0.1", "tcp:h:0", "tcp:h:65536",
                                 "udpin:h:x", "serial:", "/dev/ttyACM0,fast", "/dev/ttyACM0,0", "udp:::1:5"])
def test_anything_else_is_a_value_error_naming_it(bad):
    with pytest.raises(ValueError, match="link URL"):
        parse_url(bad)


def test_an_endpoint_prints_as_the_pymavlink_spelling():
    assert str(parse_url("udpout://127.0.0.1:14550")) == "udpout:127.0.0.1:14550"
    assert str(parse_url("tcp:1.2.3.4:5")) == "tcp:1.2.3.4:5"
    assert str(parse_url("serial:///dev/ttyUSB0:921600")) == "/dev/ttyUSB0,921600"


def test_datagram_decoding_skips_junk_false_magic_and_truncation():
    m = mav.MAVLink(None, 255, 190)
    a = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m)
    b = mav.MAVLink_param_request_list_message(1, 1).pack(m)
    unknown = bytes([0xFD, 2, 0, 0, 0, 255, 190, 0x10, 0x27, 0x00, 1, 2, 0, 0])  # id 10000: nobody knows it
    link = UdpLink("t", parse_url("udpout:127.0.0.1:9"), 1)
    try:
        got = link.decode_datagram(b"\x00\xfd\x05" + a + b"junk" + b + unknown + a[:7], arrived=12.5)
        assert [r.msg.get_type() for r in got] == ["HEARTBEAT", "PARAM_REQUEST_LIST"]
        assert all(r.authentic and not r.signed and r.arrived == 12.5 for r in got)  # no signing: by policy
        assert link.stats.rx_bad + link.stats.rx_unknown >= 2
        assert link.decode_datagram(b"") == [] and link.decode_datagram(bytes([0xFD]) * 300) == []
    finally:
        link.close()


def test_a_receive_stops_after_a_datagram_of_a_frame_type_and_the_rest_waits():
    """What comes behind a step's frame (telemetry) is read by the next call, not before the frame is handled."""
    enc = mav.MAVLink(None, 1, 1)
    hb = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc)
    sensor = mav.MAVLink_etgoa_sensor_message(10, 3, 1.0, 2.0, 0, 0, 0, 0, 0, 0).pack(enc)
    nvi = mav.MAVLink_named_value_int_message(10, b"craters", 0).pack(enc)
    link = UdpLink("t", parse_url(f"udpin:127.0.0.1:{free_port()}"), 1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for d in (hb, sensor, nvi, nvi):
            tx.sendto(d, ("127.0.0.1", link.endpoint.port))
        time.sleep(0.1)
        first = link.receive(stop_after=frozenset({"ETGOA_SENSOR"}))
        assert [r.msg.get_type() for r in first] == ["HEARTBEAT", "ETGOA_SENSOR"]
        assert [r.msg.get_type() for r in link.receive(stop_after=frozenset({"ETGOA_SENSOR"}))] == \
            ["NAMED_VALUE_INT"] * 2
    finally:
        tx.close()
        link.close()


def _frames(n, sysid=1):
    enc = mav.MAVLink(None, sysid, 1)
    return [mav.MAVLink_named_value_int_message(i, b"n", i).pack(enc) for i in range(n)]


def test_stream_framing_survives_any_cut_junk_and_false_magic_bytes():
    pieces = [b"\x00junk\xfd\x01"] + [f if i % 3 else b"\xfe" + f for i, f in enumerate(_frames(20))]
    stream = b"".join(pieces)
    last_byte = [end - 1 for end in itertools.accumulate(len(p) for p in pieces)][1:]  # of each frame
    link = open_link("t", "udpout:127.0.0.1:9", 1)  # its _take: CRC, unknown ids, signing, as every link
    try:
        for cut in (1, 2, 7, 13, 64, len(stream)):
            framer, got = StreamFramer(link._take, link.valid), []
            for i in range(0, len(stream), cut):
                got += framer.feed(stream[i:i + cut], arrived=float(i))  # "read" at its offset
            assert [r.msg.value for r in got] == list(range(20)), cut
            # a frame arrives with the read that completed it, not with the one that started it
            assert [r.arrived for r in got] == [float(b // cut * cut) for b in last_byte], cut
            assert not framer.buf  # nothing left waiting
    finally:
        link.close()


def _pump(links, until, timeout=3.0):
    """{link name: messages received} once `until` holds, or after `timeout`."""
    end = time.monotonic() + timeout
    got = {l.name: [] for l in links}
    while time.monotonic() < end and not until(got):
        select.select(links, [], [], 0.02)
        for l in links:
            got[l.name] += [r.msg for r in l.receive()]
    return got


def _hb():
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def test_a_tcp_server_serves_one_client_at_a_time_and_the_next_after_it_hangs_up():
    port = free_port(TCP)
    srv = open_link("srv", f"tcpin:127.0.0.1:{port}", 1)
    a = open_link("a", f"tcp:127.0.0.1:{port}", 255, 190)
    b = open_link("b", f"tcp:127.0.0.1:{port}", 255, 191)
    try:
        a.send(_hb())
        got = _pump([srv, a, b], lambda g: g["srv"])
        assert {m.get_srcComponent() for m in got["srv"]} == {190}
        b.send(_hb())  # connected at TCP level, but waiting in the backlog: never heard, never answered
        srv.send(_hb())
        got = _pump([srv, a, b], lambda g: g["a"], 1.0)
        assert got["a"] and not got["b"] and not any(m.get_srcComponent() == 191 for m in got["srv"])
        a.close()
        end = time.monotonic() + 5
        while time.monotonic() < end and not any(m.get_srcComponent() == 191 for m in got["srv"]):
            b.send(_hb())
            got = _pump([srv, b], lambda g: g["srv"], 0.3)
        assert any(m.get_srcComponent() == 191 for m in got["srv"]) and srv.stats.connects == 2
    finally:
        for l in (srv, a, b):
            l.close()


def test_a_tcp_client_reconnects_when_its_server_comes_back():
    port = free_port(TCP)
    cli = open_link("cli", f"tcp:127.0.0.1:{port}", 255, 190)
    try:
        for round_ in range(2):
            srv = open_link("srv", f"tcpin:127.0.0.1:{port}", 1)
            try:
                end = time.monotonic() + 5
                got = []
                while time.monotonic() < end and not got:
                    cli.send(_hb())
                    got = _pump([srv, cli], lambda g: g["srv"], 0.2)["srv"]
                assert got, f"round {round_}"
            finally:
                srv.close()
            _pump([cli], lambda g: not cli.connected, 2)  # it notices the server went away
            assert not cli.connected
        assert cli.stats.connects == 2
    finally:
        cli.close()


def test_a_port_in_use_is_refused_not_shared():
    port = free_port()
    first = open_link("first", f"udpin:127.0.0.1:{port}", 1)
    try:
        with pytest.raises(LinkOpenError, match=f"udpin:127.0.0.1:{port}: port {port} is already in use"):
            open_link("second", f"udpin:127.0.0.1:{port}", 1)
    finally:
        first.close()
    with pytest.raises(LinkOpenError, match="cannot open serial port /dev/etgoa-no-such-tty"):
        open_link("s", "/dev/etgoa-no-such-tty,57600", 1)


def test_signing_on_a_tcp_link_admits_signed_frames_only():
    key = b"k" * 32
    port = free_port(TCP)
    srv = open_link("srv", f"tcpin:127.0.0.1:{port}", 1)
    good = open_link("good", f"tcp:127.0.0.1:{port}", 255, 190)
    try:
        signing.enable(srv, signing.SigningState(key), link_id=0)
        good.send(_hb())  # unsigned: refused
        got = _pump([srv, good], lambda g: srv.stats.rx_rejected)
        assert not got["srv"] and srv.stats.rx_rejected == 1
        signing.enable(good, signing.SigningState(key), link_id=3)
        good.send(_hb())
        end, recs = time.monotonic() + 3, []
        while time.monotonic() < end and not recs:
            select.select([srv, good], [], [], 0.02)
            recs += srv.receive()
            good.receive()
        assert [r.msg.get_type() for r in recs] == ["HEARTBEAT"]
        assert (recs[0].authentic, recs[0].signed, recs[0].link_id) == (True, True, 3)
    finally:
        srv.close()
        good.close()


def test_a_serial_line_nobody_reads_never_blocks_the_sender():
    import os

    master, slave = os.openpty()  # the far end (master) is never read: the line fills up
    link = open_link("s", f"{os.ttyname(slave)},57600", 1)
    try:
        t0 = time.monotonic()
        for _ in range(20_000):  # ~420 kB: far beyond the pty's buffer and OUT_MAX
            link.send(_hb())
        assert time.monotonic() - t0 < 10
        assert link.stats.tx_errors > 0 and link.stats.tx_messages > 0  # whole frames dropped, the rest queued
        os.set_blocking(master, False)
        data = os.read(master, 4096)
        assert data[:1] == b"\xfd"  # what did go out starts at a frame boundary
    finally:
        link.close()
        os.close(master)
        os.close(slave)
