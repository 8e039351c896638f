"""`navigation = "straight"` over MAVLink: the SITL drives the straight line from where each goal was
given (the companion's mission upload), and the companion's rollouts model it, so a lockstep episode
decides exactly as the in-process one, goal changes (new legs) included."""
import pytest

from etgoa.experiments.inprocess_episode import run_episode
from mission_specs import load_spec
from mission_specs.model.policies import spec_policies
from tests.support import ROOT
from tests.support.e2e import with_spec_changes
from tests.support.sensing import run_lockstep

pytestmark = pytest.mark.integration
SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps", "goals_chosen", "goals_per_step")


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    # the dynamic world with both sides driving straight lines: surprises, and goal changes mid-run
    text = (ROOT / "mission_specs" / "experiment1_dynamic.toml").read_text()
    assert "fov_radius = 10.0\n" in text
    src = tmp_path_factory.mktemp("specs") / "dynamic_straight.toml"
    src.write_text(text.replace("fov_radius = 10.0\n", 'fov_radius = 10.0\nnavigation = "straight"\n', 1))
    spec = load_spec(with_spec_changes(src, src.with_name("dynamic_straight_300.toml"), rollouts=300))
    return spec, spec_policies(spec)


def _reference(spec, policies, seed: int) -> dict:
    ref = run_episode(spec, policies, "etgoa", seed)
    return dict(ref.summary(), goals_chosen=[spec.goals[a.chosen].name for a in ref.assessments],
                goals_per_step=list(ref.goals_per_step))


@pytest.fixture(scope="module")
def changing(straight):
    """The first episode seed whose in-process run changes goal (a new leg from where it was given):
    found, not pinned, so that a change to the agent's draws keeps the test about what it tests."""
    spec, policies = straight
    for seed in range(40):
        want = _reference(spec, policies, seed)
        if len(set(want["goals_chosen"])) > 1:
            return seed, want
    pytest.fail("no episode of 40 changes goal")


@pytest.mark.parametrize("case", ["plain", "goal change"])
def test_straight_line_navigation_in_lockstep_decides_as_in_process(straight, changing, case):
    spec, policies = straight
    seed, want = changing if case == "goal change" else (1, _reference(spec, policies, 1))
    got = run_lockstep(spec, policies, "etgoa", seed, timeout_s=240.0)
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}


def test_the_sitl_flag_drives_the_line_over_a_spec_that_does_not_say(straight, changing, tmp_path):
    """`etgoa sitl --navigation straight` on a spec without the field: the same episode as a spec with it."""
    import dataclasses

    spec, policies = straight
    plain = tmp_path / "dynamic_300.toml"
    with_spec_changes(ROOT / "mission_specs" / "experiment1_dynamic.toml", plain, rollouts=300)
    assert "navigation" not in plain.read_text()
    model = dataclasses.replace(spec, path=str(plain))  # the companion's view says straight; the file does not
    seed, want = changing
    got = run_lockstep(model, policies, "etgoa", seed, sitl_args=("--navigation", "straight"), timeout_s=240.0)
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}
    without = run_lockstep(model, policies, "etgoa", seed, timeout_s=240.0)  # the SITL drives its grid policy
    assert {k: without[k] for k in SAME} != {k: want[k] for k in SAME}
