"""Sensing sources (companion/sensing): the virtual sensor is the truth's sensor on the same map; map
files and perception payloads are parsed with bounds and refused whole, never raising elsewhere."""
import json
import math

import numpy as np
import pytest

from companion.sensing import Reading, counts, make_sensing
from companion.sensing.perception import (
    MAX_HAZARDS,
    MAX_PAYLOAD,
    PerceptionSensing,
    parse,
)
from companion.sensing.virtual import VirtualSensing, load_map, parse_map
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.model.kernel import Grid, MapTables, detections
from mission_specs import Hazard, load_spec
from tests.support.e2e import DEMO, wait_for
from tests.support.feed import peer_connecting, peer_listening


@pytest.fixture(scope="module")
def view():
    return AgentView.of(load_spec(DEMO))


def chart(seed):
    return a_priori_map(load_spec(DEMO), seed)


def test_virtual_reading_is_the_truth_sensor_on_the_same_map(view):
    hazards = chart(8)
    assert len(hazards) > 5
    w = view.world
    grid = Grid(w.width, w.height)
    tables = MapTables.build(grid, hazards, view.vehicle.fov_radius)
    sensing = VirtualSensing(hazards, view.vehicle.fov_radius)
    seen_dust = seen_crater = 0
    for x in range(w.width):
        for y in range(w.height):
            c = grid.cell(x, y)
            r = sensing.read(0, x, y)
            assert (r.craters, r.dust) == (tables.craters_fov[c], tables.dust_fov[c]), (x, y)
            assert (r.in_dust, r.crater_hit) == (bool(tables.in_dust[c]), bool(tables.in_crater[c])), (x, y)
            assert r.detections == detections(hazards, x, y, view.vehicle.fov_radius)
            seen_dust += r.in_dust
            seen_crater += r.crater_hit
    assert seen_dust and seen_crater  # both inside-tests were exercised


def test_virtual_default_map_is_the_a_priori_map_of_the_seed(view):
    s = make_sensing("virtual", view, chart(8))
    assert np.array_equal(s.hazards, chart(8))
    assert not np.array_equal(make_sensing("virtual", view, chart(9)).hazards, s.hazards)
    with pytest.raises(ValueError, match="choose one of"):
        make_sensing("lidar", view, chart(0))
    with pytest.raises(ValueError, match="zenoh session"):
        make_sensing("zenoh", view, chart(0))


def test_map_files_json_and_toml(view, tmp_path):
    j = tmp_path / "m.json"
    j.write_text(json.dumps({"schema": "etgoa.hazard_map/1", "hazards": [
        {"kind": "crater", "x": 10, "y": 12, "r": 3}, {"kind": "dust", "x": 4.5, "y": 6}]}))
    t = tmp_path / "m.toml"
    t.write_text('schema = "etgoa.hazard_map/1"\n[[hazards]]\nkind = "crater"\nx = 10\ny = 12\nr = 3\n'
                 '[[hazards]]\nkind = "dust"\nx = 4.5\ny = 6\n')
    want = np.array([[10, 12, 3, 0], [4.5, 6, 2.0, 1]], float)
    assert np.array_equal(load_map(str(j), view), want)
    assert np.array_equal(load_map(str(t), view), want)
    s = make_sensing("virtual", view, chart(0), str(t))
    r = s.read(0, 10, 14)
    assert (r.craters, r.dust, r.crater_hit, r.in_dust) == (1, 1, True, False)


@pytest.mark.parametrize("doc,why", [
    ([], "an object"), ({"schema": "etgoa.hazard_map/2", "hazards": []}, "schema"),
    ({"hazards": {}}, "list"), ({"hazards": [{"kind": "rock", "x": 1, "y": 1}]}, "kind"),
    ({"hazards": [{"kind": "dust", "x": "a", "y": 1}]}, "numbers"),
    ({"hazards": [{"kind": "dust", "x": 1, "y": 1, "r": float("nan")}]}, "finite"),
    ({"hazards": [{"kind": "dust", "x": 1, "y": 1, "r": 0}]}, "finite"),
    ({"hazards": [{"kind": "dust", "x": 500, "y": 1}]}, "off the"),
    ({"hazards": [{"kind": "dust", "y": 1}]}, "numbers"),
])
def test_bad_map_entries_fail_the_load_saying_why(doc, why):
    with pytest.raises(ValueError, match=why):
        parse_map(doc, 50, 50)


def test_unreadable_map_file(view, tmp_path):
    with pytest.raises(ValueError, match="No such file"):
        load_map(str(tmp_path / "none.json"), view)
    bad = tmp_path / "b.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="b.json"):
        load_map(str(bad), view)


def _payload(hazards, **extra) -> bytes:
    return json.dumps({"schema": "etgoa.detections/1", "hazards": hazards, **extra}).encode()


def test_perception_payload_parsing_and_bounds():
    hz, dust = parse(_payload([{"kind": "crater", "x": 3, "y": 4, "r": 2.5}], in_dust=True), 50, 50)
    assert hz == (Hazard("crater", 3.0, 4.0, 2.5),) and dust is True
    assert parse(_payload([]), 50, 50) == ((), None)
    bad = [b"x" * (MAX_PAYLOAD + 1), b"{", b"[]", b"\xff\xfe", json.dumps({"schema": "other"}).encode(),
           _payload({}), _payload([{"kind": "crater", "x": 1, "y": 1, "r": 1}] * (MAX_HAZARDS + 1)),
           _payload([{"kind": "rock", "x": 1, "y": 1, "r": 1}]), _payload([{"kind": "dust", "x": True, "y": 1, "r": 1}]),
           _payload([{"kind": "dust", "x": 1, "y": 1, "r": -1}]), _payload([{"kind": "dust", "x": 1e9, "y": 1, "r": 1}]),
           _payload([{"kind": "dust", "x": 1, "y": 1}]), _payload([], in_dust="yes"), _payload([5]),
           b'{"schema": "etgoa.detections/1", "hazards": [{"kind": "dust", "x": NaN, "y": 1, "r": 1}]}',
           b"[" * 100000]
    for p in bad:
        with pytest.raises(ValueError):
            parse(p, 50, 50)


def test_counts_from_reported_hazards():
    r = counts((Hazard("crater", 0, 0, 2), Hazard("dust", 5, 5, 1), Hazard("dust", 1, 0, 3)), 1, 0)
    assert r == Reading(r.detections, 1, 2, True, True)
    assert counts((), 0, 0) == Reading((), 0, 0, False, False)


def test_perception_over_a_real_zenoh_session(view, endpoint, sessions):
    """A perception process publishes on etgoa/<vehicle>/detections; bad payloads are counted, never raised."""
    sensing = PerceptionSensing(peer_listening(endpoint), view, "rover7")
    try:
        assert sensing.key == "etgoa/rover7/detections"
        assert sensing.read(0, 1, 1) == Reading((), 0, 0, False, False) and sensing.empty_reads == 1
        pub = sessions(peer_connecting(endpoint))
        good = _payload([{"kind": "dust", "x": 2, "y": 2, "r": 3}, {"kind": "crater", "x": 9, "y": 9, "r": 1}])

        def sent_and_got(payload, field, n):
            pub.put(sensing.key, payload)
            return getattr(sensing, field) >= n
        wait_for(lambda: sent_and_got(good, "received", 1), 10, "a detections message")
        for p in (b"garbage", b"\x00" * 10, _payload([{"kind": "dust", "x": math.inf}])):
            pub.put(sensing.key, p)
        wait_for(lambda: sensing.dropped >= 3, 5, "bad payloads counted")
        r = sensing.read(3, 2, 3)
        assert (r.craters, r.dust, r.in_dust, r.crater_hit) == (1, 1, True, False)
        pub.put("etgoa/other/detections", _payload([]))  # another vehicle's: not ours
        pub.put(sensing.key, _payload([], in_dust=False))
        wait_for(lambda: sensing.read(4, 2, 2).detections == (), 5, "the latest message wins")
    finally:
        sensing.close()
