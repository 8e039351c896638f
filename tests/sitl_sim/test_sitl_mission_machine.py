"""The mission protocol state machine, without sockets: feed messages in, read what it sends."""
import pytest

from sitl_sim.services.mission import (
    ITEM_TIMEOUT,
    MAX_RETRIES,
    MissionItem,
    MissionProtocol,
    MissionStore,
    Peer,
)
from tests.support.sitl import mav, waypoint

GCS = Peer("gcs-link", 255, 190)
OTHER = Peer("other-link", 254, 190)


def make():
    store = MissionStore()
    stored = []
    home = MissionItem(0, mav.MAV_FRAME_GLOBAL_INT, 16, 0, 1, 0, 0, 0, 0, 400150000, -1052705000, 1624.0)
    proto = MissionProtocol(store, lambda: home, on_stored=lambda: stored.append(len(store.items)))
    return proto, store, stored


def items(n):
    return [waypoint(i, 400150000 + 100 * i, -1052705000 + 100 * i) for i in range(n)]


def types(out):
    return [(m.get_type(), getattr(m, "seq", getattr(m, "type", None))) for m, _ in out]


def upload(proto, its, peer=GCS, t=0.0):
    out = proto.handle(mav.MAVLink_mission_count_message(1, 1, len(its), 0), peer, t)
    for it in its:
        assert types(out) == [("MISSION_REQUEST_INT", it.seq)]
        out = proto.handle(it, peer, t)
    return out


def test_upload_in_order_is_accepted_and_stored():
    proto, store, stored = make()
    out = upload(proto, items(4))
    assert types(out) == [("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]
    assert out[0][1] == GCS and out[0][0].target_system == 255
    assert len(store.items) == 4 and store.current == 1 and stored == [4]


def test_out_of_sequence_and_duplicate_items_are_dropped_and_rerequested():
    proto, store, _ = make()
    its = items(3)
    assert types(proto.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, 0)) == [("MISSION_REQUEST_INT", 0)]
    assert types(proto.handle(its[0], GCS, 0)) == [("MISSION_REQUEST_INT", 1)]
    assert types(proto.handle(its[2], GCS, 0)) == [("MISSION_REQUEST_INT", 1)]  # ahead: dropped
    assert types(proto.handle(its[0], GCS, 0)) == [("MISSION_REQUEST_INT", 1)]  # duplicate: dropped
    assert types(proto.handle(its[1], GCS, 0)) == [("MISSION_REQUEST_INT", 2)]
    assert types(proto.handle(its[2], GCS, 0)) == [("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]
    assert [i.seq for i in store.items] == [0, 1, 2]


def test_lost_item_is_rerequested_after_the_item_timeout_then_the_upload_is_cancelled():
    proto, store, _ = make()
    upload(proto, items(3))  # an old mission that must survive
    proto.handle(mav.MAVLink_mission_count_message(1, 1, 5, 0), GCS, 10.0)
    assert proto.poll(10.0 + ITEM_TIMEOUT / 2) == []
    t = 10.0
    for retry in range(MAX_RETRIES):
        t += ITEM_TIMEOUT
        assert types(proto.poll(t)) == [("MISSION_REQUEST_INT", 0)], retry
    t += ITEM_TIMEOUT
    assert types(proto.poll(t)) == [("MISSION_ACK", mav.MAV_MISSION_OPERATION_CANCELLED)]
    assert t - 10.0 == pytest.approx(1.5)  # the spec's default timeout
    assert proto.upload is None and proto.cancelled_uploads == 1
    assert len(store.items) == 3  # atomic: the old mission is intact
    assert proto.poll(t + 5) == []


def test_a_retry_that_arrives_resets_the_retry_count():
    proto, _, _ = make()
    its = items(2)
    proto.handle(mav.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 0)
    for k in range(MAX_RETRIES):
        proto.poll((k + 1) * ITEM_TIMEOUT)
    t = MAX_RETRIES * ITEM_TIMEOUT
    assert types(proto.handle(its[0], GCS, t)) == [("MISSION_REQUEST_INT", 1)]
    for k in range(MAX_RETRIES):  # a fresh budget for item 1
        assert types(proto.poll(t + (k + 1) * ITEM_TIMEOUT)) == [("MISSION_REQUEST_INT", 1)]
    assert types(proto.handle(its[1], GCS, t + 2)) == [("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]


def test_lost_final_ack_is_repeated_when_the_last_item_comes_again():
    proto, _, stored = make()
    its = items(2)
    upload(proto, its)
    assert types(proto.handle(its[1], GCS, 0.5)) == [("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]
    assert stored == [2]  # not stored twice
    assert proto.handle(its[1], GCS, 5.0) == []  # long after: a stray item, ignored


def test_legacy_mission_item_floats_are_converted():
    proto, store, _ = make()
    proto.handle(mav.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 0)
    proto.handle(mav.MAVLink_mission_item_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 40.0, -105.0, 0), GCS, 0)
    out = proto.handle(mav.MAVLink_mission_item_message(1, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1,
                                                       0, 0, 0, 0, 40.0151234, -105.2701234, 0), GCS, 0)
    assert types(out) == [("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]
    assert (store.items[1].x, store.items[1].y) == (400151234, -1052701234)


def test_download_reports_home_at_zero_and_answers_legacy_requests_with_item_int():
    proto, store, _ = make()
    upload(proto, items(3))
    out = proto.handle(mav.MAVLink_mission_request_list_message(1, 1, 0), GCS, 0)
    assert out[0][0].get_type() == "MISSION_COUNT" and out[0][0].count == 3
    home = proto.handle(mav.MAVLink_mission_request_int_message(1, 1, 0, 0), GCS, 0)[0][0]
    assert (home.seq, home.x, home.y) == (0, 400150000, -1052705000)
    legacy = proto.handle(mav.MAVLink_mission_request_message(1, 1, 2, 0), GCS, 0)[0][0]
    assert legacy.get_type() == "MISSION_ITEM_INT" and legacy.seq == 2 and legacy.x == store.items[2].x
    bad = proto.handle(mav.MAVLink_mission_request_int_message(1, 1, 3, 0), GCS, 0)
    assert types(bad) == [("MISSION_ACK", mav.MAV_MISSION_INVALID_SEQUENCE)]


def test_fence_and_rally_have_count_zero_and_refuse_uploads():
    proto, _, _ = make()
    for mtype in (1, 2):
        out = proto.handle(mav.MAVLink_mission_request_list_message(1, 1, mtype), GCS, 0)
        assert (out[0][0].get_type(), out[0][0].count, out[0][0].mission_type) == ("MISSION_COUNT", 0, mtype)
        out = proto.handle(mav.MAVLink_mission_count_message(1, 1, 3, mtype), GCS, 0)
        assert types(out) == [("MISSION_ACK", mav.MAV_MISSION_UNSUPPORTED)]
        out = proto.handle(mav.MAVLink_mission_clear_all_message(1, 1, mtype), GCS, 0)
        assert types(out) == [("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]


def test_clear_and_empty_upload_clear_the_mission():
    proto, store, _ = make()
    upload(proto, items(3))
    assert types(proto.handle(mav.MAVLink_mission_clear_all_message(1, 1, 0), GCS, 0)) == [
        ("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]
    assert not store.has_mission and store.count == 1  # home remains
    upload(proto, items(3))
    assert types(proto.handle(mav.MAVLink_mission_count_message(1, 1, 0, 0), GCS, 0)) == [
        ("MISSION_ACK", mav.MAV_MISSION_ACCEPTED)]
    assert not store.has_mission


def test_second_client_is_denied_while_an_upload_runs_and_bad_frames_end_it():
    proto, store, _ = make()
    proto.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, 0)
    assert types(proto.handle(mav.MAVLink_mission_count_message(1, 1, 2, 0), OTHER, 0)) == [
        ("MISSION_ACK", mav.MAV_MISSION_DENIED)]
    assert proto.handle(items(3)[0], OTHER, 0) == []  # not its transfer
    proto.handle(items(3)[0], GCS, 0)
    bad = mav.MAVLink_mission_item_int_message(1, 1, 1, mav.MAV_FRAME_BODY_FRD, 16, 0, 1, 0, 0, 0, 0, 1, 1, 0, 0)
    assert types(proto.handle(bad, GCS, 0)) == [("MISSION_ACK", mav.MAV_MISSION_UNSUPPORTED_FRAME)]
    assert proto.upload is None and not store.has_mission
    assert types(proto.handle(mav.MAVLink_mission_count_message(1, 1, 5000, 0), GCS, 0)) == [
        ("MISSION_ACK", mav.MAV_MISSION_NO_SPACE)]
