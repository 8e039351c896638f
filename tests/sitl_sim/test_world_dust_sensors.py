"""Dust degrades the truth world's sensors: the position fix scatters and hazards in view go
unreported, drawn from the sensor stream only when the truth says so; the agent's cell is its
position filter's estimate, in-process as over MAVLink (tests/e2e/test_e2e_transport_equivalence)."""
from __future__ import annotations

import numpy as np
import pytest

from etgoa.experiments.inprocess_episode import run_episode, sensed
from companion.position import PositionEstimator
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.model.kernel import detections
from mission_specs.model.policies import spec_policies
from mission_specs import parse_spec
from sitl_sim.world import DeliveryWorld

# a 20 x 20 world whose start lies in a wide dust zone with craters around it
BASE = """[world]
size = [20, 20]
start = [10, 10]
[[goals]]
name = "G"
cell = [18, 18]
[hazards]
dust = [[10, 10, 6.0]]
craters = [[4, 4], [16, 4], [4, 16], [13, 6], [6, 13], [15, 15]]
[episode]
steps = 60
delivery_budget = 60
[assessment]
rollouts = 50
horizon = 60
[policy]
episodes = 200
"""


def world(truth: str = "", vehicle: str = "") -> tuple[DeliveryWorld, object]:
    spec = parse_spec(BASE + (f"[vehicle]\n{vehicle}\n" if vehicle else "") + (f"[truth]\n{truth}\n" if truth else ""),
                      "dusty.toml")
    return DeliveryWorld(spec, spec_policies(spec)), spec


def walk(w: DeliveryWorld, seed: int, steps: int = 400):
    """Hold the rover in place (time passes, sensors read) and yield each observation."""
    yield w.reset(seed)
    for _ in range(steps):
        yield w.step(None)


def test_without_sensor_noise_the_reports_are_the_truth():
    w, spec = world()
    for o in walk(w, 0, 50):
        assert o.in_dust
        assert w.measured == (o.x, o.y)
        assert len(o.detections) == o.craters + o.dust == len(detections(w.hazards, o.x, o.y, 10.0))


def test_position_scatters_in_dust_with_the_truths_sigma():
    w, spec = world(truth="dust_position_noise_m = 2.0")  # cell_size_m 1: sigma 2 cells
    err = np.array([(w.measured[0] - o.x, w.measured[1] - o.y) for o in walk(w, 3)])
    assert np.all(err != 0.0)
    # 401 steps x 2 axes: the sample sd of N(0, 2) lies within 2 +- 0.3 far beyond 4 sigma
    assert abs(err.std() - 2.0) < 0.3 and abs(err.mean()) < 0.3
    assert all(float(np.float32(m)) == m for m in err.ravel() + 0)  # single precision, as the frame carries it


def test_hazards_in_view_are_missed_in_dust_at_the_truths_rate():
    w, spec = world(truth="dust_miss = 0.3")
    shown = total = 0
    for o in walk(w, 5):
        full = detections(w.hazards, o.x, o.y, 10.0)
        assert set(o.detections) <= set(full)
        assert o.craters == sum(h.kind == "crater" for h in o.detections) and o.dust == len(o.detections) - o.craters
        shown, total = shown + len(o.detections), total + len(full)
    # 401 steps x 7 hazards, binomial sd 0.005: 0.7 +- 0.03 does not flake
    assert abs(shown / total - 0.7) < 0.03


def test_the_agent_drives_on_its_filters_estimate_not_the_true_cell():
    w, spec = world(truth="dust_position_noise_m = 3.0", vehicle="dust_position_noise_m = 3.0")
    view = AgentView.of(spec)
    obs = w.reset(1)
    pos = PositionEstimator.for_view(view, *w.measured)
    moved = 0
    for _ in range(100):
        truth = w.step(None)
        agent = sensed(w, truth, pos)
        assert (agent.craters, agent.dust, agent.detections) == (truth.craters, truth.dust, truth.detections)
        moved += (agent.x, agent.y) != (truth.x, truth.y)
    assert moved > 20  # sigma 3 cells, filtered: the estimate is off the cell often, not always


@pytest.mark.parametrize("belief", ["certain", "probabilistic"])
def test_the_rollouts_predict_the_hazards_a_dusty_sensor_reports(belief):
    # the model's dust_miss thins every predicted count in dust; the rover starts deep in dust. Almost
    # no unmapped hazards in the prior: a sensor that misses half in dust also says less about the
    # cells around (fewer unmapped hazards ruled out), which would raise the counts it predicts
    import dataclasses
    from companion.core import new_core
    means = {}
    for q in (0.0, 0.5):
        w, spec = world(vehicle=f"dust_miss = {q}")
        spec = dataclasses.replace(spec, belief=dataclasses.replace(spec.belief, kind=belief, unmapped_per_map=1e-3))
        view = AgentView.of(spec)
        core = new_core(view, spec_policies(spec), "etgoa", 0)
        core.reset(w.reset(0), a_priori_map(spec, 0))
        v = core.predictions.predicted("craters", 1)[core.predictions.running(1)]  # step 1, still in dust
        means[q] = v.mean()
    assert means[0.0] > 0 and abs(means[0.5] / means[0.0] - 0.5) < 0.1


@pytest.mark.parametrize("belief", ["certain", "probabilistic"])
def test_an_episode_runs_under_dust_degraded_sensors(belief):
    # the model knows dust hides hazards (a smaller rate than the truth's): the belief must not
    # refute what it merely failed to see, and the rollouts thin their predicted counts in dust
    w, spec = world(truth="dust_miss = 0.5\ndust_position_noise_m = 1.0", vehicle="dust_miss = 0.2")
    import dataclasses
    spec = dataclasses.replace(spec, belief=dataclasses.replace(spec.belief, kind=belief))
    r = run_episode(spec, spec_policies(spec), "etgoa", 2)
    assert r.steps > 0 and r.assessments[0].step == 0
