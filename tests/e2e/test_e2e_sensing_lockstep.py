"""`--sensing virtual` against this project's SITL, in lockstep: with the map the truth uses (a static
world: the a-priori map of the seed), the virtual sensor's readings are the SITL's, so every decision
is the dialect path's, which is the in-process episode's (test_e2e_transport_equivalence). And goals
by MAV_CMD_DO_REPOSITION (GUIDED) instead of missions drive to the same goals at the same steps."""
import numpy as np
import pytest

from companion.sensing.virtual import VirtualSensing, load_map
from etgoa.experiments.inprocess_episode import run_episode
from etgoa_msgs.mavlink.modes import RoverMode
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from tests.support import ROOT
from tests.support.e2e import DEMO, with_spec_changes
from tests.support.sensing import map_file, run_lockstep, wall

pytestmark = pytest.mark.integration
SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps", "goals_chosen", "goals_per_step")


def reference(spec, policies, seed: int) -> dict:
    """The in-process episode, with the goal choices spelled as the companion's summary has them."""
    ref = run_episode(spec, policies, "etgoa", seed)
    return dict(ref.summary(), goals_chosen=[spec.goals[a.chosen].name for a in ref.assessments],
                goals_per_step=list(ref.goals_per_step))
STATIC = ROOT / "mission_specs" / "experiment1_static.toml"


@pytest.fixture(scope="module")
def static(tmp_path_factory):
    spec = load_spec(with_spec_changes(STATIC, tmp_path_factory.mktemp("specs") / "static_300.toml", rollouts=300))
    return spec, spec_policies(spec)


@pytest.mark.parametrize("seed", [0, 3])
def test_virtual_sensing_in_lockstep_decides_as_the_dialect(static, seed):
    spec, policies = static
    view = AgentView.of(spec)
    want = reference(spec, policies, seed)
    got = run_lockstep(spec, policies, "etgoa", seed, VirtualSensing(a_priori_map(spec, seed), view.vehicle.fov_radius))
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}
    assert got["rejected"] == {}


def test_a_virtual_map_that_is_not_the_world_changes_the_decisions(static, tmp_path):
    """The check above can fail: a surveyed map with a wall the world lacks is sensed, and acted on."""
    spec, policies = static
    view = AgentView.of(spec)
    want = reference(spec, policies, 0)
    path = map_file(tmp_path / "m.json", np.vstack([a_priori_map(spec, 0), np.array(wall(12, 0, 49, r=1.5, every=1))]))
    got = run_lockstep(spec, policies, "etgoa", 0, VirtualSensing(load_map(str(path), view), view.vehicle.fov_radius))
    assert got["trigger_steps"] != want["trigger_steps"]


@pytest.mark.parametrize("seed", [0, 8])
def test_goals_by_reposition_in_lockstep(seed):
    spec = load_spec(DEMO)
    policies = spec_policies(spec)
    want = reference(spec, policies, seed)
    got = run_lockstep(spec, policies, "etgoa", seed, goal_by="reposition")
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}
    assert got["mode"] in (RoverMode.GUIDED, RoverMode.HOLD)  # driven in GUIDED (HOLD once the episode ended)
    assert got["mode"] != RoverMode.AUTO
