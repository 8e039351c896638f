"""Transport equivalence: in lockstep, an episode over MAVLink (a SITL process and the companion)
makes the same goal choices at the same steps, with the same outcome, as the in-process run."""
import signal
import threading
import time

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from etgoa.experiments.mavlink_episode import EpisodeError, run_episode_mavlink
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from tests.support.e2e import DEMO, DYNAMIC, with_spec_changes

pytestmark = pytest.mark.integration
SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps")
# demo.toml seed 0 delivers at A1, seed 4 breaks on the way, seed 8 re-targets A3 -> A1 at step 36
CASES = [("demo", "etgoa", (0, 4, 8)), ("demo", "periodic", (0, 8)), ("demo", "goa", (0, 4)),
         ("demo", "random", (0, 8)), ("dynamic", "etgoa", (0, 1, 2)), ("dynamic", "periodic", (1,)),
         ("dynamic", "goa", (0, 1)), ("dynamic", "random", (2,)), ("dusty", "etgoa", (0, 1, 2))]
# dusty: the dynamic world with dust degrading the sensors (position scatter, missed hazards), the
# agent's model of it differing from the truth's


def dusty_copy(src, dst):
    text = src.read_text().replace("[vehicle]\n", "[vehicle]\ndust_position_noise_m = 1.5\ndust_miss = 0.2\n", 1)
    dst.write_text(text + "\n[truth]\ndust_position_noise_m = 2.5\ndust_miss = 0.3\n")
    return dst


@pytest.fixture(scope="module")
def specs(tmp_path_factory):
    # Experiment 1's dynamic world with fewer rollouts, for speed (the SITL reads the copy too)
    fast = with_spec_changes(DYNAMIC, tmp_path_factory.mktemp("specs") / "dynamic_300.toml", rollouts=300)
    dusty = dusty_copy(fast, fast.with_name("dusty_300.toml"))
    out = {}
    for name, path in (("demo", DEMO), ("dynamic", fast), ("dusty", dusty)):
        spec = load_spec(path)
        out[name] = (spec, spec_policies(spec))
    assert out["dynamic"][0].assessment.rollouts == 300
    assert out["dusty"][0].truth_vehicle.dust_miss == 0.3 and out["dusty"][0].vehicle.dust_miss == 0.2
    return out


@pytest.mark.parametrize("name,strategy,seeds", CASES, ids=[f"{n}-{s}" for n, s, _ in CASES])
def test_mavlink_episode_equals_the_in_process_episode(specs, name, strategy, seeds):
    spec, policies = specs[name]
    for seed in seeds:
        ref = run_episode(spec, policies, strategy, seed)
        want = ref.summary()
        got = run_episode_mavlink(spec, policies, strategy, seed, timeout_s=90)
        assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}, f"seed {seed}"
        assert got["goals_chosen"] == [spec.goals[a.chosen].name for a in ref.assessments], f"seed {seed}"
        assert got["goals_per_step"] == ref.goals_per_step, f"seed {seed}"  # the goal driven at every step


def _when_at_step(agents, step, action):
    """A thread that calls action() once the companion (agents[0]) has handled `step`."""
    def watch():
        end = time.monotonic() + 60
        while time.monotonic() < end:
            if agents and agents[0].last_step >= step:
                action()
                return
            time.sleep(0.001)
    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


def test_an_episode_whose_sitl_dies_is_an_error_not_a_short_result(specs):
    # (the SITL once crashed on an int16 overflow at high speedups; the runner returned the
    # episode so far, steps 23, as if it had ended)
    spec, policies = specs["demo"]
    agents, procs = [], []
    _when_at_step(agents, 10, lambda: procs[0].kill())
    with pytest.raises(EpisodeError, match="exited"):
        run_episode_mavlink(spec, policies, "etgoa", 0, keep_agent=agents, on_start=procs.append)


def test_an_episode_that_stalls_is_an_error_after_its_timeout(specs):
    spec, policies = specs["demo"]
    agents, procs = [], []
    timeout = 6.0

    def freeze():
        procs[0].send_signal(signal.SIGSTOP)
        time.sleep(timeout)  # past the deadline, then let it go so it can be stopped
        procs[0].send_signal(signal.SIGCONT)
    t = _when_at_step(agents, 10, freeze)
    t0 = time.monotonic()
    with pytest.raises(EpisodeError, match="no end after"):
        run_episode_mavlink(spec, policies, "etgoa", 0, timeout_s=timeout, keep_agent=agents, on_start=procs.append)
    assert time.monotonic() - t0 < timeout + 8
    t.join(timeout + 2)
