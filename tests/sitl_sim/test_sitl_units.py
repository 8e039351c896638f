"""Small pure parts: geo frame, step clock, routing and dispatch, params (the links' own: tests/etgoa_msgs)."""
import math

import pytest

from etgoa_msgs.mavlink.received import Received
from mission_specs.model.geo import GridFrame
from mission_specs import load_spec
from sitl_sim.clock import IDLE_RESEND_S, RESEND_S, StepClock
from sitl_sim.dispatch import Dispatcher
from sitl_sim.services.params import INT, REAL, ParamDef, ParamTable
from sitl_sim.services.routing import Routes
from tests.support import STATIC
from tests.support.sitl import mav


def test_geo_roundtrip_and_orientation():
    f = GridFrame.from_spec(load_spec(STATIC))
    lat0, lon0 = f.cell_to_latlon(0, 0)
    assert (lat0, lon0) == (f.origin_lat, f.origin_lon)
    lat, lon = f.cell_to_latlon(10, 0)
    assert lat == pytest.approx(lat0) and lon > lon0  # x is east
    lat, lon = f.cell_to_latlon(0, 10)
    assert lat > lat0 and lon == pytest.approx(lon0)  # y is north
    for x, y in [(0, 0), (49, 49), (17, 3)]:
        assert f.e7_to_cell(*f.cell_to_e7(x, y)) == pytest.approx((x, y), abs=0.01)  # 1e-7 degree is ~1 cm
        assert f.nearest_cell(*f.cell_to_latlon(x, y)) == (x, y)
    n, e = f.latlon_to_ned(*f.cell_to_latlon(3, 4))
    assert (n, e) == pytest.approx((4 * f.cell_size_m, 3 * f.cell_size_m), abs=1e-6)
    assert f.nearest_cell(*f.cell_to_latlon(-5, 80)) == (0, 49)  # clipped to the grid


def test_clock_real_time_cadence():
    c = StepClock(speedup=2.0)
    assert c.period == 0.5
    c.start(10.0)
    assert not c.step_due(10.4, True) and c.step_due(10.5, True)
    assert not c.step_due(10.5, running=False)
    c.on_step(10.6, 1)
    assert c.next_step_at(True) == pytest.approx(11.0)  # cadence kept, not drifting by the lateness
    c.on_step(20.0, 2)  # after a stall: no catch-up burst
    assert c.next_step_at(True) == pytest.approx(20.5)


def test_clock_lockstep_waits_for_the_ack_of_the_published_step():
    c = StepClock(speedup=0, lockstep=True)
    c.start(0.0)
    c.on_publish(0.0)
    assert c.next_step_at(True) == math.inf
    assert c.next_publish_at() == pytest.approx(RESEND_S)  # unacked: republish soon
    assert not c.on_ack(3) and c.next_step_at(True) == math.inf  # wrong step
    assert c.on_ack(0) and c.step_due(0.01, True)
    assert not c.on_ack(0)  # duplicate ack
    c.on_step(0.01, 1)
    c.on_publish(0.01)
    assert not c.step_due(5.0, True)
    c.on_ack(1)
    assert c.next_publish_at() == pytest.approx(0.01 + IDLE_RESEND_S)


def test_routing_rules():
    class L:  # a link stand-in
        pass
    gcs, comp = L(), L()
    r = Routes(1, 1)
    m = mav.MAVLink(None, 255, 190)
    hb = m.decode(bytearray(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m)))
    r.learn(hb, gcs)
    mc = mav.MAVLink(None, 1, 191)
    txt = mc.decode(bytearray(mav.MAVLink_statustext_message(6, b"hi", 0, 0).pack(mc)))
    r.learn(txt, comp)
    links = [gcs, comp]
    assert r.decide(txt, comp, links) == (True, [gcs])  # untargeted: handled and forwarded
    to_gcs = mav.MAVLink_command_ack_message(1, 0, 0, 0, 255, 190)
    assert r.decide(to_gcs, comp, links) == (False, [gcs])
    to_us = mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.decide(to_us, gcs, links) == (True, [])
    to_comp = mav.MAVLink_command_long_message(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.decide(to_comp, gcs, links) == (False, [comp])
    to_system = mav.MAVLink_command_long_message(1, 0, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.decide(to_system, gcs, links) == (True, [comp])
    nobody = mav.MAVLink_command_long_message(42, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert r.decide(nobody, gcs, links) == (False, [])


def test_dispatch_learns_routes_from_authentic_records_only():
    class L:  # a link stand-in that keeps what is forwarded to it
        def __init__(self):
            self.sent = []

        def send_frame(self, raw):
            self.sent.append(raw)

    class Outbox:
        def send_all(self, pairs):
            assert not pairs

    gcs, comp = L(), L()
    handled = []
    d = Dispatcher(Routes(1, 1), [gcs, comp], {"HEARTBEAT": lambda m, peer: handled.append(peer) or []},
                   Outbox(), own=(1, 1), fault=pytest.fail)
    enc = mav.MAVLink(None, 42, 190)  # a sender claiming to be system 42, on the companion's link
    hb = enc.decode(bytearray(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc)))
    to_42 = mav.MAVLink(None, 255, 190).decode(bytearray(
        mav.MAVLink_command_long_message(42, 190, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav.MAVLink(None, 255, 190))))
    d.handle(Received(hb, authentic=False), comp)
    assert gcs.sent == [hb.get_msgbuf()] and len(handled) == 1  # forwarded and handled as ever ...
    d.handle(Received(to_42, authentic=True), gcs)
    assert comp.sent == []  # ... but it taught no route: nothing for system 42 goes its way
    d.handle(Received(hb, authentic=True), comp)
    d.handle(Received(to_42, authentic=True), gcs)
    assert comp.sent == [to_42.get_msgbuf()]  # an authentic one does


def test_param_table_types_ranges_readonly():
    seen = []
    t = ParamTable([ParamDef("A", 1, INT, 0, 10), ParamDef("B", 0.5, REAL, 0, 1), ParamDef("C", 3, INT, readonly=True)],
                   lambda n, v: seen.append((n, v)))
    assert t.set("A", 7.4) == (True, "") and t["A"] == 7.0
    assert t.set("A", 11)[0] is False and t["A"] == 7
    assert t.set("B", math.nan)[0] is False
    assert t.set("C", 4)[0] is False and t.set("C", 4, force=True)[0] and t["C"] == 4
    assert seen == [("A", 7.0)]
    v = t.value_msg("A")
    assert (v.param_id, v.param_value, v.param_type, v.param_count, v.param_index) == ("A", 7.0, INT, 3, 0)
    assert t.lookup(b"B", -1) == "B" and t.lookup(b"", 2) == "C" and t.lookup(b"Z", -1) is None


def test_param_changes_reach_the_world_without_sockets():
    from tests.support import DEMO

    from mission_specs.model.policies import spec_policies
    from sitl_sim.vehicle import Vehicle

    spec = load_spec(DEMO)
    v = Vehicle(spec, spec_policies(spec), links=[])  # no links: the autopilot alone
    wide = v.world.tables.craters_fov.copy()
    assert v.params.set("SIM_FOV_RADIUS", 1.0)[0]
    assert (v.world.tables.craters_fov <= wide).all() and (v.world.tables.craters_fov < wide).any()
    assert v.params.set("SIM_BREAK_HITS", 9)[0] and v.world.spec.truth_vehicle.breaking_hits == 9
    assert v.world.spec.vehicle.breaking_hits == 5  # SIM_* change the truth, never the agent's model
    assert v.params.set("WP_RADIUS", 6.0)[0] and v.world.spec.world.reach_radius == pytest.approx(3.0)
    assert v.params.set("SIM_SPEEDUP", 4.0)[0] and v.clock.period == pytest.approx(0.25)
    assert v.params.set("SIM_LOCKSTEP", 1)[0] and v.clock.lockstep
    assert spec.vehicle.breaking_hits == 5  # the loaded spec itself is untouched
