"""companion.live.intake over frame sequences, no sockets: one frame never starts, ends or restarts an episode."""
from types import SimpleNamespace

import pytest

from companion.live import plausibility as pl
from companion.live.episode_state import Episode
from companion.live.frames import FrameKind
from companion.live.intake import Intake
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.agent_view import AgentView
from mission_specs import load_spec
from tests.support import DEMO

LOCK = mav.ETGOA_SENSOR_FLAGS_LOCKSTEP
VIEW = AgentView.of(load_spec(DEMO))


class FakeLink:
    def __init__(self):
        self.now = 100.0
        self.vehicle = SimpleNamespace(last_heartbeat=0.0, armed=True)

    def clock(self):
        return self.now


def frame(step, ms, x=10.0, y=10.0, hits=0, flags=LOCK, comp=1, craters=0, dust=0, n=0):
    m = mav.MAVLink_etgoa_sensor_message(ms, step, x, y, craters, dust, hits, n, flags, 0)
    m.pack(mav.MAVLink(None, 1, comp))  # sets the header: system 1, component `comp`
    return m


@pytest.fixture
def intake():
    return Intake(pl.Limits.of(VIEW), FakeLink())


def running(last_step=20, ms=5000):
    ep = Episode(witnessed=True, last_step=last_step, vehicle_ms=ms, core=object())
    ep.history = pl.History(last_step, 10.0, 10.0, 0, True)
    return ep


def test_an_episode_starts_only_when_a_second_frame_bears_out_the_first(intake):
    ep = Episode()
    assert intake.admit(ep, frame(3, 100, flags=LOCK | mav.ETGOA_SENSOR_FLAGS_BROKEN, hits=5)) == (None, False)
    assert intake.admit(ep, frame(0, 110)) == (None, False)  # not the same frame: a new first frame
    assert intake.admit(ep, frame(0, 310)) == (FrameKind.NEXT, False)  # the vehicle republished it
    assert ep.witnessed


def test_a_restart_needs_two_frames_and_a_disarmed_heartbeat_since_the_claim(intake):
    ep, link = running(), intake.link
    assert intake.admit(ep, frame(0, 10)) == (None, False)  # one reboot claim
    link.vehicle.last_heartbeat, link.vehicle.armed = 101.0, False
    assert intake.admit(ep, frame(0, 210)) == (FrameKind.REBOOT, True)


def test_forged_restart_frames_while_the_vehicle_drives_on_are_refused(intake):
    ep, link = running(), intake.link
    for k in range(5):  # earlier steps, newer clocks: "new episodes on the same boot"
        assert intake.admit(ep, frame(15 + k, 6000 + 1000 * k)) == (None, False)
    link.vehicle.last_heartbeat = 101.0  # the vehicle's heartbeat: armed, driving
    assert intake.admit(ep, frame(19, 11000)) == (None, False)
    assert intake.admit(ep, frame(21, 5100, x=11.0)) == (FrameKind.NEXT, False)  # its real next frame
    assert intake.witness is None and intake.rejected["implausible"] == 1  # the claim was voided


def test_a_next_frame_that_contradicts_the_history_or_the_ranges_is_counted(intake):
    ep = running()
    assert intake.admit(ep, frame(21, 5100, hits=4)) == (None, False)
    assert intake.admit(ep, frame(21, 5100, x=3.4e38)) == (None, False)
    assert intake.admit(ep, frame(21, 5100, comp=191)) == (None, False)
    assert intake.rejected == {"implausible": 2, "malformed": 1}


def test_forged_counts_are_counted_implausible_and_never_reach_the_episode(intake):
    ep = running()
    assert intake.admit(ep, frame(21, 5100, craters=65535, dust=65535)) == (None, False)  # a MITM on an unsigned link
    assert intake.admit(ep, frame(21, 5100, n=1024, craters=1024)) == (None, False)
    assert intake.rejected == {"implausible": 2}
    assert intake.admit(ep, frame(21, 5100, craters=2, dust=1, n=3)) == (FrameKind.NEXT, False)
