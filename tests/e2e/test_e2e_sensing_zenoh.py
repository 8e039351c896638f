"""`--sensing zenoh`: a perception process publishes detections on etgoa/<vehicle>/detections and the
companion, on a MAVSDK-server autopilot with only standard telemetry, senses through it: the row
of craters it reports across the first goal's route surprises the core, which re-targets and
delivers. Garbage on the same key in between is dropped, never acted on, never a crash."""
import json
import re
import threading

import numpy as np
import pytest

from companion.sensing.virtual import VirtualSensing
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support.e2e import DEMO, peer_connect, wait_for
from tests.support.feed import peer_listening
from tests.support.sensing import start_vehicle, wall

pytestmark = pytest.mark.integration
SEED = 5  # demo.toml seed 5 first chooses A2, whose route the wall crosses
WALL_Y = 27


def perception(session, key: str, vehicle, sensing, stop: threading.Event, sent: list) -> None:
    """A stand-in perception process: where the vehicle says it is, the surveyed hazards in view."""
    garbage = [b"{", b"\xff" * 64, json.dumps({"schema": "etgoa.detections/1", "hazards": [{"kind": "x"}]}).encode()]
    while not stop.wait(0.03):
        at = re.findall(r"^at (\d+) (\d+)$", vehicle.output(), re.M)
        x, y = map(int, at[-1]) if at else (10, 10)
        seen = sensing.read(0, x, y).detections
        session.put(key, json.dumps({"schema": "etgoa.detections/1", "hazards": [
            {"kind": h.kind, "x": h.x, "y": h.y, "r": h.r} for h in seen]}))
        session.put(key, garbage[len(sent) % len(garbage)])
        sent.append((x, y))
        session.put(key, json.dumps({"schema": "etgoa.detections/1", "hazards": [
            {"kind": h.kind, "x": h.x, "y": h.y, "r": h.r} for h in seen]}))  # the good one is the latest


def test_perception_over_zenoh_drives_the_companion_on_a_mavsdk_autopilot(procs, feedwatch, endpoint):
    view = AgentView.of(load_spec(DEMO))
    surveyed = VirtualSensing(np.vstack([a_priori_map(load_spec(DEMO), SEED), np.array(wall(WALL_Y, 4, 24))]),
                              view.vehicle.fov_radius)
    watch = feedwatch(peer_listening(endpoint))
    port = free_port()
    vehicle = start_vehicle(procs, DEMO, f"udpout://127.0.0.1:{port}", "--tick", "0.1")
    wait_for(lambda: "ready" in vehicle.output(), 20, "the MAVSDK vehicle")
    stop, sent = threading.Event(), []
    pub = threading.Thread(target=perception, args=(watch.session, "etgoa/mav3/detections", vehicle, surveyed,
                                                    stop, sent), daemon=True)
    pub.start()
    try:
        comp = procs.start("companion", "companion", DEMO, "--connect", f"udpin:127.0.0.1:{port}", "--vehicle-id",
                           "mav3", "--seed", SEED, "--sensing", "zenoh",
                           "--authority", "command", "--arm",  # not the project's SITL: driven on purpose
                           *peer_connect(endpoint))
        assert comp.wait(90) == 0, comp.output()
    finally:
        stop.set()
        pub.join(5)
    out = comp.output()
    assert "outcome: delivered at A1" in out, out
    assert "payload dropped" in out  # the garbage was seen and refused
    changed = watch.events("mav3", "goal_changed")
    assert changed and changed[0]["detail"]["from"] == "A2"
    tele = watch.of("mav3", "telemetry")
    assert any(h["y"] == WALL_Y for t in tele for h in t["seen"]), "the perception's wall never reached the core"
    assert all(t["y"] < WALL_Y - 1 for t in tele)
