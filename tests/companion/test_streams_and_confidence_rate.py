"""companion.streams asks for what it reads and names what never came; Reports repeats the confidence at its rate."""
import logging
import time
from types import SimpleNamespace

from companion.live.reports import Reports
from companion.streams import NEEDED, WATCH_S, StreamRequests
from etgoa_msgs.mavlink import etgoa as mav


class FakeLink:
    target = (1, 1)

    def __init__(self):
        self.sent = []
        self.now = 0.0

    def send(self, m):
        self.sent.append(m)

    def clock(self):
        return self.now


def test_every_needed_stream_is_asked_with_set_message_interval_then_request_data_stream_on_refusal():
    link = FakeLink()
    s = StreamRequests(link)
    s.start(0.0)
    asked = {int(m.param1): m.param2 for m in link.sent}
    assert all(m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL and (m.target_system, m.target_component) == (1, 1)
               for m in link.sent)
    assert asked == {mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 250_000, mav.MAVLINK_MSG_ID_MISSION_CURRENT: 1_000_000}
    link.sent.clear()
    s.on_ack(mav.MAVLink_command_ack_message(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_RESULT_UNSUPPORTED, 0, 0, 1, 191))
    assert sorted(m.req_stream_id for m in link.sent) == sorted(stream for _, _, stream in NEEDED.values())
    assert all(m.get_type() == "REQUEST_DATA_STREAM" and m.start_stop == 1 for m in link.sent)
    s.on_ack(mav.MAVLink_command_ack_message(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_RESULT_UNSUPPORTED, 0, 0, 1, 191))
    assert len(link.sent) == 2  # once


def test_a_stream_that_never_comes_is_named_once_with_what_to_set(caplog):
    link = FakeLink()
    s = StreamRequests(link)
    s.start(0.0)
    s.note("MISSION_CURRENT")
    with caplog.at_level(logging.INFO, logger="etgoa.companion"):
        s.check(WATCH_S - 0.1)
        assert not [r for r in caplog.records if r.levelno == logging.WARNING]
        link.now = WATCH_S
        s.check(WATCH_S)  # unanswered: the older request, and another wait
        assert [m.get_type() for m in link.sent[-1:]] == ["REQUEST_DATA_STREAM"]
        s.check(WATCH_S + 1)
        link.now = 3 * WATCH_S
        s.check(3 * WATCH_S)
        s.check(4 * WATCH_S)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and warnings[0].startswith("no GLOBAL_POSITION_INT from the vehicle")
    assert "SRn_POSITION" in warnings[0] and "MISSION_CURRENT" not in warnings[0]


def test_the_confidence_goes_out_at_its_rate_between_assessments():
    sent = []
    r = Reports(sent.append, "rover1", ["A1", "A2"], confidence_hz=20.0)
    r.tick()
    assert sent == []  # nothing assessed yet: nothing to repeat
    rec = SimpleNamespace(goals=[SimpleNamespace(goal=0, confidence=0.2), SimpleNamespace(goal=1, confidence=0.7)],
                          chosen_assessment=SimpleNamespace(confidence=0.7))
    r.confidence(rec)
    assert [m.name for m in sent] == ["conf_A1", "conf_A2", "conf"]
    r.tick()
    assert len(sent) == 3  # not due yet
    time.sleep(0.06)
    r.tick()
    assert [m.name for m in sent[3:]] == ["conf_A1", "conf_A2", "conf"] and len({m.time_boot_ms for m in sent[3:]}) == 1
    off = Reports(sent.append, "rover1", ["A1", "A2"], confidence_hz=0)
    off.confidence(rec)
    n = len(sent)
    time.sleep(0.01)
    off.tick()
    assert len(sent) == n  # 0: only at assessments
    r.close()
    off.close()
