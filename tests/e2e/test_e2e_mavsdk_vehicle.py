"""The companion against an autopilot nobody here wrote: MAVSDK 4.1's server plugins (MissionRawServer,
TelemetryServer, ActionServer, ParamServer) in tests/support/mavsdk_vehicle.py, as its own process.

The vehicle sends only standard telemetry (no ETGOA dialect), so the companion makes its own steps
from GLOBAL_POSITION_INT and senses with `--sensing virtual`: the map file adds a row of craters
across the first goal's route that the spec's a-priori map lacks. The companion must connect,
assess, upload missions MAVSDK's mission server accepts, notice the surprise, re-target, report
(zenoh feed, and STATUSTEXT as MAVSDK receives it), drive the vehicle to a delivery, and survive
the vehicle being killed and started again.
"""
import re

import numpy as np
import pytest

from mission_specs.model.chart import a_priori_map
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support.e2e import DEMO, peer_connect, wait_for
from tests.support.feed import peer_listening
from tests.support.sensing import map_file, start_vehicle, wall

pytestmark = pytest.mark.integration
SEED = 5  # demo.toml seed 5 first chooses A2, at (14, 40) north of the start (10, 10)
WALL_Y = 27  # the surprise: craters across the vehicle's route to A2 (it drives x first, then y)
# not the project's SITL, so the companion would only advise: this test vehicle is ours to drive
OWN_IT = ("--authority", "command", "--arm")


def surprise_map(tmp_path):
    return map_file(tmp_path / "surveyed.json", np.vstack([a_priori_map(load_spec(DEMO), SEED), np.array(wall(WALL_Y, 4, 24))]))


def links(transport: str):
    port = free_port()
    if transport == "udp":
        return f"udpout://127.0.0.1:{port}", f"udpin:127.0.0.1:{port}"
    return f"tcpin://127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"  # the autopilot serves, the companion dials


def statustexts(vehicle) -> list[str]:
    return re.findall(r"^statustext 1/191 \d+ (.*)$", vehicle.output(), re.M)


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_companion_retargets_and_delivers_on_a_mavsdk_autopilot(procs, feedwatch, endpoint, tmp_path, transport):
    watch = feedwatch(peer_listening(endpoint))
    vurl, curl = links(transport)
    vehicle = start_vehicle(procs, DEMO, vurl, "--tick", "0.1")
    wait_for(lambda: "ready" in vehicle.output(), 20, "the MAVSDK vehicle")
    comp = procs.start("companion", "companion", DEMO, "--connect", curl, "--vehicle-id", "mav1", "--seed", SEED,
                       "--sensing", "virtual", "--sensing-map", surprise_map(tmp_path), *OWN_IT, *peer_connect(endpoint))
    assert comp.wait(90) == 0, comp.output()
    out = comp.output()
    assert "outcome: delivered at A1" in out, out
    # the companion's exit does not wait for its last feed messages or its last text (printed by
    # the vehicle process) to arrive
    watch.ended("mav1")
    wait_for(lambda: "ETGOA delivered at A1 t=" in " ".join(statustexts(vehicle)), 5, "the delivered text")
    kinds = [(e["kind"], e.get("detail", {})) for e in watch.events("mav1")]
    assert kinds[0][0] == "started" and kinds[0][1]["goal"] == "A2"
    changed = [d for k, d in kinds if k == "goal_changed"]
    assert changed and changed[0]["from"] == "A2" and changed[-1]["to"] == "A1"
    assert kinds[-1][0] == "delivered" and kinds[-1][1]["goal"] == "A1"
    assessments = watch.of("mav1", "assessment")
    assert [a["trigger"] for a in assessments][:2] == ["initial", "surprise"]
    tele = watch.of("mav1", "telemetry")
    assert tele and max(t["step"] for t in tele) >= 30
    assert all(t["y"] < WALL_Y - 1 for t in tele), "the vehicle drove into the wall it was warned of"
    assert any(h["y"] == WALL_Y for t in tele for h in t["seen"]), "the wall was never in view"
    vout = vehicle.output()
    assert vout.count("mission 2 items (SUCCESS)") >= 2  # MAVSDK's mission server took both missions
    assert "armed" in vout and "mode MISSION" in vout and "reached 1" in vout
    texts = statustexts(vehicle)
    assert any(t.startswith("ETGOA A2 conf") for t in texts) and "ETGOA delivered at A1 t=" in " ".join(texts)


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_companion_survives_a_restart_of_the_mavsdk_vehicle(procs, feedwatch, endpoint, transport):
    watch = feedwatch(peer_listening(endpoint))
    vurl, curl = links(transport)
    vehicle = start_vehicle(procs, DEMO, vurl, "--tick", "0.15")
    wait_for(lambda: "ready" in vehicle.output(), 20, "the MAVSDK vehicle")
    comp = procs.start("companion", "companion", DEMO, "--connect", curl, "--vehicle-id", "mav2", "--seed", SEED,
                       "--sensing", "virtual", "--link-timeout", "1", *OWN_IT, *peer_connect(endpoint))
    wait_for(lambda: "at 14 14" in vehicle.output(), 40, "the vehicle on its way")
    vehicle.kill()
    wait_for(lambda: watch.events("mav2", "link_lost"), 10, "link_lost on the feed")
    again = start_vehicle(procs, DEMO, vurl, "--tick", "0.1", name="mavsdk-again")
    assert comp.wait(90) == 0, comp.output()
    out = comp.output()
    assert "outcome: delivered at A2" in out, out
    assert "vehicle restarted" in out
    watch.ended("mav2")  # (the exit does not wait for the last feed messages to arrive)
    started = watch.events("mav2", "started")
    assert [s["detail"]["episode"] for s in started] == [1, 2]
    assert started[1]["detail"]["vehicle_restarts"] == 1 and started[1]["detail"]["resumed"] is False
    assert watch.events("mav2", "delivered")
    vout = again.output()
    assert "mission 2 items (SUCCESS)" in vout and "reached 1" in vout  # the new vehicle was re-tasked
    assert "ETGOA vehicle restarted: new episode" in statustexts(again)
