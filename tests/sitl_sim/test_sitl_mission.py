"""The mission protocol over UDP against the real process: upload, download, retries, timeouts, AUTO."""
import pytest

from mission_specs import load_spec
from tests.support import DEMO
from tests.support.sitl import goal_e7, mav, waypoint

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)


def mission_to_goals(goals):
    home = waypoint(0, 0, 0)
    return [home] + [waypoint(i + 1, *goal_e7(SPEC, g)) for i, g in enumerate(goals)]


def test_upload_download_roundtrip_with_home_at_zero(sitl):
    c = sitl(DEMO).gcs
    items = mission_to_goals([0, 1, 2])
    assert c.upload(items).type == mav.MAV_MISSION_ACCEPTED
    got = c.download()
    assert [m.seq for m in got] == [0, 1, 2, 3]
    assert [(m.x, m.y) for m in got[1:]] == [(i.x, i.y) for i in items[1:]]
    home = got[0]
    assert (home.x, home.y) == goal_e7_start()
    assert got[1].current == 1  # the current item is flagged
    # reports sent before the upload finished may still be pending: wait for one that knows the new mission
    cur = c.wait("MISSION_CURRENT", lambda m: m.total == 3)
    assert cur.seq == 1


def goal_e7_start():
    from mission_specs.model.geo import GridFrame
    return GridFrame.from_spec(SPEC).cell_to_e7(*SPEC.world.start)


def test_dropped_requests_are_retried_by_the_vehicle(sitl):
    c = sitl(DEMO).gcs
    items = mission_to_goals([0, 1, 2])
    # the client "loses" the first request for items 1 and 3: the vehicle asks again after 250 ms
    ack = c.upload(items, drop_requests={1, 3})
    assert ack.type == mav.MAV_MISSION_ACCEPTED
    assert len(c.download()) == 4


def test_out_of_sequence_items_are_rerequested(sitl):
    c = sitl(DEMO).gcs
    items = mission_to_goals([0, 1])
    c.send(mav.MAVLink_mission_count_message(1, 1, 3, 0))
    assert c.wait("MISSION_REQUEST_INT").seq == 0
    c.send(items[2])  # ahead of time
    assert c.wait("MISSION_REQUEST_INT").seq == 0
    c.send(items[0])
    assert c.wait("MISSION_REQUEST_INT").seq == 1
    c.send(items[0])  # duplicate
    assert c.wait("MISSION_REQUEST_INT").seq == 1
    c.send(items[1])
    assert c.wait("MISSION_REQUEST_INT").seq == 2
    c.send(items[2])
    assert c.wait("MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED


def test_client_vanishing_mid_upload_times_out_cleanly(sitl):
    s = sitl(DEMO)
    c = s.gcs
    assert c.upload(mission_to_goals([0])).type == mav.MAV_MISSION_ACCEPTED  # the mission to keep
    c.send(mav.MAVLink_mission_count_message(1, 1, 4, 0))
    first = c.wait("MISSION_REQUEST_INT")
    import time
    t0 = time.monotonic()
    repeats = [c.wait("MISSION_REQUEST_INT", timeout=1) for _ in range(5)]  # then it goes quiet
    assert all(r.seq == 0 for r in repeats) and first.seq == 0
    ack = c.wait("MISSION_ACK", timeout=3)
    assert ack.type == mav.MAV_MISSION_OPERATION_CANCELLED
    assert 1.0 < time.monotonic() - t0 < 2.5
    assert len(c.download()) == 2  # old mission intact
    # and another client can upload right away
    assert s.companion.upload(mission_to_goals([1, 2])).type == mav.MAV_MISSION_ACCEPTED


def test_legacy_item_upload_and_request(sitl):
    c = sitl(DEMO).gcs
    from mission_specs.model.geo import GridFrame
    lat, lon = GridFrame.from_spec(SPEC).cell_to_latlon(SPEC.goals[0].x, SPEC.goals[0].y)
    c.send(mav.MAVLink_mission_count_message(1, 1, 2, 0))
    for seq in (0, 1):
        assert c.wait({"MISSION_REQUEST_INT", "MISSION_REQUEST"}).seq == seq
        c.send(mav.MAVLink_mission_item_message(1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 0, 0, 0,
                                                lat, lon, 0))
    assert c.wait("MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED
    c.send(mav.MAVLink_mission_request_message(1, 1, 1, 0))
    item = c.wait("MISSION_ITEM_INT")
    # float32 degrees lose ~0.3 m: the legacy message is imprecise, but lands in the goal's cell
    fx, fy = GridFrame.from_spec(SPEC).e7_to_cell(item.x, item.y)
    assert (round(fx), round(fy)) == (SPEC.goals[0].x, SPEC.goals[0].y)
    assert abs(item.x - goal_e7(SPEC, 0)[0]) < 100


def test_fence_rally_clear(sitl):
    c = sitl(DEMO).gcs
    for mtype in (1, 2):
        c.send(mav.MAVLink_mission_request_list_message(1, 1, mtype))
        m = c.wait("MISSION_COUNT")
        assert (m.count, m.mission_type) == (0, mtype)
    c.upload(mission_to_goals([0, 1]))
    c.send(mav.MAVLink_mission_clear_all_message(1, 1, 0))
    assert c.wait("MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED
    assert len(c.download()) == 1  # just home


def test_auto_set_current_and_mission_start(sitl):
    s = sitl(DEMO, "--speedup", 100)
    c = s.gcs
    c.upload(mission_to_goals([0, 1, 2]))
    assert c.param_set("SIM_BREAK_HITS", 1000, mav.MAV_PARAM_TYPE_INT32).param_value == 1000
    assert c.param_set("SIM_EP_STEPS", 2000, mav.MAV_PARAM_TYPE_INT32).param_value == 2000
    # DO_SET_MISSION_CURRENT 224: skip straight to item 3; MISSION_CURRENT says so
    assert c.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 3).result == 0
    c.wait("MISSION_CURRENT", lambda m: m.seq == 3)
    assert c.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == mav.MAV_RESULT_DENIED
    # MISSION_START 300 from item 2: switches to AUTO and drives
    assert c.command(mav.MAV_CMD_MISSION_START, 2, 3).result == 0
    c.wait("HEARTBEAT", lambda m: m.custom_mode == 10)
    c.wait("MISSION_CURRENT", lambda m: m.seq == 2)
    assert c.arm().result == 0
    reached = c.wait("MISSION_ITEM_REACHED", timeout=20)
    assert reached.seq == 2
    c.wait("STATUSTEXT", lambda m: m.text.startswith(f"Reached goal {SPEC.goals[1].name}"))
    assert c.wait("MISSION_ITEM_REACHED", timeout=20).seq == 3
    c.wait("STATUSTEXT", lambda m: m.text == "Mission complete")
    c.wait("HEARTBEAT", lambda m: m.custom_mode == 4)  # then HOLD
