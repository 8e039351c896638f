"""`--sensing obstacle` against this project's SITL with `--obstacle-distance`, in lockstep: a whole
dynamic mission sensed only through the standard OBSTACLE_DISTANCE (+ ATTITUDE for its heading).
The map event at step 10 is seen through the ranges, surprises the core, which re-assesses and
changes goal, and the episode decides exactly as the in-process episode fed the same messages
(etgoa.experiments.obstacle_sensing), while malformed OBSTACLE_DISTANCE frames slipped in before
every genuine one (a man in the middle, with the vehicle's identity) are dropped and counted."""
import struct

import pytest

from companion.sensing.obstacle import ObstacleSensing
from etgoa.experiments.inprocess_episode import run_episode
from etgoa.experiments.obstacle_sensing import ObstacleWorld
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs import load_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.policies import spec_policies
from tests.support import ROOT
from tests.support.e2e import with_spec_changes
from tests.support.sensing import run_lockstep
from mission_specs.model.chart import a_priori_map

pytestmark = pytest.mark.integration
DYNAMIC = ROOT / "mission_specs" / "experiment1_dynamic.toml"
DUSTS = ("auto", "prior")  # dust from the dialect frame, or from the a-priori map
SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps", "goals_chosen", "goals_per_step")
OD = mav.MAVLINK_MSG_ID_OBSTACLE_DISTANCE


def frame(msgid: int, payload: bytes, crc_extra: int, sysid: int = 1, compid: int = 1) -> bytes:
    """A MAVLink 2 frame with any payload and a valid CRC (so only the payload's meaning is wrong)."""
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    crc = mav.x25crc(head[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return head + payload + struct.pack("<H", crc.crc)


def hostile() -> list[bytes]:
    tx = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    body = mav.MAV_FRAME_BODY_FRD
    msgs = [mav.MAVLink_obstacle_distance_message(0, 0, [500] * 72, 5, 0, 2000, float("nan"), 0.0, body),
            mav.MAVLink_obstacle_distance_message(0, 0, [0] * 72, 0, 0, 0, 0.0, 0.0, 0),  # all zero
            mav.MAVLink_obstacle_distance_message(0, 0, [500] * 72, 5, 0, 2000, 0.0, float("inf"), body),
            mav.MAVLink_obstacle_distance_message(0, 0, [500] * 72, 5, 0, 2000, 5.0, 0.0, 99)]  # no such frame
    crc = mav.MAVLink_obstacle_distance_message.crc_extra
    return [m.pack(tx) for m in msgs] + [frame(OD, b"\x01" * 9, crc)]  # cut short: zero-filled, increment 0


def is_obstacle_distance(data: bytes) -> bool:
    return len(data) > 10 and data[0] == 0xFD and data[7] | data[8] << 8 | data[9] << 16 == OD


@pytest.fixture(scope="module")
def dynamic(tmp_path_factory):
    spec = load_spec(with_spec_changes(DYNAMIC, tmp_path_factory.mktemp("specs") / "dynamic_300.toml", rollouts=300))
    return spec, spec_policies(spec)


def reference(spec, policies, seed: int, dust: str = "auto") -> dict:
    worlds = []

    def sensed(world, view):
        worlds.append(ObstacleWorld(world, view, dust=dust))
        return worlds[-1]
    ref = run_episode(spec, policies, "etgoa", seed, sensed_world=sensed)
    m = worlds[0].sensing.map
    return dict(ref.summary(), goals_chosen=[spec.goals[a.chosen].name for a in ref.assessments],
                goals_per_step=list(ref.goals_per_step), map_changed=m.added > 0 and m.removed > 0)


def _shows_it(want: dict) -> bool:
    """Re-assessed after the step-10 event, its craters found by the sweeps (and old ones gone), and
    changed its mind."""
    return (len(want["trigger_steps"]) >= 2 and want["trigger_steps"][1] > 10 and want["map_changed"]
            and want["goals_chosen"][0] != want["goals_chosen"][-1])


@pytest.fixture(scope="module")
def cases(dynamic):
    """Per dust source, the first episode seed whose in-process run shows the mechanism: found, not
    pinned, so a change to the agent's draws keeps the test about what it tests."""
    spec, policies = dynamic
    found = {}
    for dust in DUSTS:
        for seed in range(40):
            want = reference(spec, policies, seed, dust)
            if _shows_it(want):
                found[dust] = (seed, want)
                break
        else:
            pytest.fail(f"no episode of 40 sensed with dust {dust} re-assesses after the event and changes goal")
    return found


@pytest.mark.parametrize("dust", DUSTS)
def test_a_mission_sensed_through_obstacle_distance_is_surprised_and_reassesses(dynamic, cases, dust):
    spec, policies = dynamic
    seed, want = cases[dust]
    bad = hostile()
    sensing = ObstacleSensing(AgentView.of(spec), a_priori_map(spec, seed), dust=dust)
    got = run_lockstep(spec, policies, "etgoa", seed, sensing, sitl_args=("--obstacle-distance",),
                       rewrite=lambda data: b"".join(bad) + data if is_obstacle_distance(data) else data,
                       timeout_s=240.0)
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}
    assert sensing.used >= want["steps"]  # a sweep folded in at every step
    assert sensing.map.added > 0 and sensing.map.removed > 0  # the event's craters found, the old ones gone
    assert sensing.dropped["OBSTACLE_DISTANCE"] >= 5 * want["steps"]  # every hostile one, never acted on


def test_without_the_sweeps_the_event_goes_unseen(dynamic, cases):
    """The check above can fail: a SITL that sends no OBSTACLE_DISTANCE leaves the core on its prior."""
    spec, policies = dynamic
    dust = "prior"
    seed, want = cases[dust]
    sensing = ObstacleSensing(AgentView.of(spec), a_priori_map(spec, seed), dust=dust)
    got = run_lockstep(spec, policies, "etgoa", seed, sensing, timeout_s=240.0)
    assert sensing.received == 0
    assert got["trigger_steps"] != want["trigger_steps"]
