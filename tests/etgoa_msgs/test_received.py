"""What a link vouches for: the Received record of each frame, on links with and without signing.

Frames are built by a plain pymavlink encoder (signed with the right key, a wrong one, or not
at all) and handed to a UDP link as one datagram each, the path every transport shares.
"""
import socket
import time

import pytest

from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink import signing
from etgoa_msgs.mavlink.links import UdpLink, parse_url
from etgoa_msgs.mavlink.received import Received
from etgoa_msgs.ports import free_port

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def encoder(key=None, link_id=7, sysid=1, compid=1):
    enc = mav.MAVLink(None, sysid, compid)
    if key is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing, enc.signing.link_id = key, True, link_id
        enc.signing.timestamp = signing.timestamp_now() + 1000  # newer than the receiver's start
    return enc


def heartbeat(enc) -> bytes:
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3).pack(enc)


def radio_status(enc) -> bytes:
    return mav.MAVLink_radio_status_message(200, 190, 100, 10, 8, 0, 0).pack(enc)


@pytest.fixture(params=["unsigned", "signed"])
def any_link(request):
    link = UdpLink(request.param, parse_url("udpout:127.0.0.1:9"), 1)
    if request.param == "signed":
        signing.enable(link, signing.SigningState(KEY), link_id=0)
    yield link
    link.close()


@pytest.fixture
def signed_link():
    link = UdpLink("signed", parse_url("udpout:127.0.0.1:9"), 1)
    signing.enable(link, signing.SigningState(KEY), link_id=0)
    yield link
    link.close()


@pytest.fixture
def plain_link():
    link = UdpLink("plain", parse_url("udpout:127.0.0.1:9"), 1)
    yield link
    link.close()


def test_a_verified_signature_is_authentic_and_names_its_link_id(signed_link):
    t0 = time.perf_counter()
    [r] = signed_link.decode_datagram(heartbeat(encoder(KEY, link_id=7)))
    assert (r.msg.get_type(), r.authentic, r.signed, r.link_id) == ("HEARTBEAT", True, True, 7)
    assert t0 <= r.arrived <= time.perf_counter()


@pytest.mark.parametrize("make", [heartbeat, radio_status])
def test_a_bad_signature_never_yields_an_authentic_record(signed_link, make):
    """Wrong key, or the right key over altered bytes: refused, RADIO_STATUS too (it may be unsigned, never forged)."""
    wrong_key = make(encoder(OTHER_KEY))
    tampered = bytearray(make(encoder(KEY)))
    tampered[-1] ^= 0x01  # the last byte of the signature
    for frame in (wrong_key, bytes(tampered)):
        assert signed_link.decode_datagram(frame) == []
    assert signed_link.stats.rx_rejected == 2 and signed_link.signing.rejected["bad signature"] == 2


def test_an_unsigned_frame_on_a_signed_link_is_not_authentic(signed_link):
    assert signed_link.decode_datagram(heartbeat(encoder())) == []  # not allow-listed: refused outright
    [r] = signed_link.decode_datagram(radio_status(encoder(sysid=1, compid=1)))  # claims the autopilot's identity
    assert r.msg.get_type() == "RADIO_STATUS"
    assert (r.authentic, r.signed, r.link_id) == (False, False, None)


def test_a_replayed_signed_frame_is_refused(signed_link):
    frame = heartbeat(encoder(KEY))
    assert [r.authentic for r in signed_link.decode_datagram(frame)] == [True]
    assert signed_link.decode_datagram(frame) == []  # same timestamp on the same stream: old


def test_a_link_without_signing_accepts_unsigned_traffic_by_policy(plain_link):
    [r] = plain_link.decode_datagram(heartbeat(encoder()))
    assert (r.authentic, r.signed, r.link_id) == (True, False, None)
    # a signature it has no key to check proves nothing, so the record does not claim one
    [r] = plain_link.decode_datagram(heartbeat(encoder(OTHER_KEY, link_id=5)))
    assert (r.authentic, r.signed, r.link_id) == (True, False, None)


def test_nothing_is_written_onto_the_pymavlink_message(any_link):
    frames = [heartbeat(encoder(KEY)), radio_status(encoder())]
    if any_link.signing is None:
        frames.append(heartbeat(encoder()))
    records = [r for f in frames for r in any_link.decode_datagram(f)]
    assert len(records) == len(frames)
    for frame, r in zip(frames, records):
        assert not [k for k in vars(r.msg) if k.startswith("_etgoa")]
        plain = mav.MAVLink(None, 255, 190).decode(bytearray(frame))  # pymavlink's own decoding, no link
        assert vars(r.msg).keys() == vars(plain).keys()
        assert r.msg.get_signed() is False  # pymavlink's flag stays its own: the decoder holds no key


def test_a_record_is_frozen_and_says_its_verdict():
    r = Received(mav.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3), authentic=False)
    with pytest.raises(AttributeError):
        r.authentic = True
    with pytest.raises(TypeError):
        Received(r.msg)  # no verdict, no record: authentic has no default


def test_an_unsigned_datagram_moves_no_reply_address():
    port = free_port()
    link = UdpLink("rx", parse_url(f"udpin:127.0.0.1:{port}"), 1)
    signing.enable(link, signing.SigningState(KEY), link_id=0)
    vehicle, stranger = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for sock in (vehicle, stranger):
        sock.bind(("127.0.0.1", 0))
    try:
        def deliver(sock, frame):
            sock.sendto(frame, ("127.0.0.1", port))
            end = time.monotonic() + 3
            while time.monotonic() < end:
                got = link.receive()
                if got:
                    return got
                time.sleep(0.01)
            raise AssertionError("datagram not received")

        assert [r.authentic for r in deliver(vehicle, heartbeat(encoder(KEY)))] == [True]
        assert link.peer == vehicle.getsockname()
        assert [r.authentic for r in deliver(stranger, radio_status(encoder()))] == [False]
        assert link.peer == vehicle.getsockname()  # the unproven RADIO_STATUS took no replies
    finally:
        vehicle.close()
        stranger.close()
        link.close()
