"""As an operator runs it: `etgoa sitl --obstacle-distance --navigation straight` and `etgoa companion
--sensing obstacle --navigation straight --obstacle-dust prior` as processes on a spec that says
neither. The companion's outcome line is the in-process episode's: standard sensing and the
autopilot's navigation model together, from the command line alone."""
import dataclasses

import pytest

from etgoa.experiments.obstacle_sensing import run_obstacle_episode
from etgoa_msgs.ports import free_port
from mission_specs import load_spec
from mission_specs.model.policies import spec_policies
from tests.support import ROOT

pytestmark = pytest.mark.integration
SPEC = ROOT / "mission_specs" / "experiment1_dynamic.toml"
SEED = 1


def test_flags_alone_give_the_in_process_episode(procs):
    plain = load_spec(SPEC)
    assert plain.vehicle.navigation == "policy"
    spec = dataclasses.replace(plain, vehicle=dataclasses.replace(plain.vehicle, navigation="straight"))
    # the first seed that re-assesses on the way (found, not pinned: the premise is a random outcome)
    policies = spec_policies(spec)
    seed, ref = next(((s, r) for s in range(SEED, SEED + 40)
                      for r in [run_obstacle_episode(spec, policies, "etgoa", s, "prior")] if len(r.assessments) > 1),
                     (None, None))
    assert ref is not None, "no seed of 40 re-assesses on the way"
    want = (f"outcome: {'delivered' if ref.delivered else 'broken' if ref.broken else 'not_delivered'} "
            f"at {spec.goals[ref.assessments[-1].chosen].name} after step {ref.steps}, {len(ref.assessments)} assessments")
    onboard, gcs = free_port(), free_port()
    companion = procs.companion(SPEC, onboard, "rover1", "--sensing", "obstacle", "--obstacle-dust", "prior",
                                "--navigation", "straight", "--no-feed", seed=seed)
    procs.sitl(SPEC, onboard, gcs, "--lockstep", "--speedup", 0, "--obstacle-distance", "--navigation", "straight",
               seed=seed)
    assert companion.wait(180) == 0, procs.outputs()
    assert want in companion.output(), (want, companion.output()[-1500:])
