"""The onboard install: the companion, the SITL and the text ground station run without the lab's packages
(scipy, matplotlib, filterpy, selenium), and what replaced them onboard computes what they computed."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from tests.support import PYTHON, ROOT

LAB = ("scipy", "matplotlib", "filterpy", "selenium")

ONBOARD = f"""
import sys
for name in {LAB!r}:
    sys.modules[name] = None  # as if not installed: importing one fails
import companion.cli, companion.live, companion.feed, sitl_sim.cli, sitl_sim.world, etgoa.commands.gcs
from companion.position import PositionEstimator
from companion.warmup import warm
from mission_specs import load_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.model.policies import spec_policies
from sitl_sim.world import DeliveryWorld
spec = load_spec("mission_specs/experiment1_dynamic.toml")
view = AgentView.of(spec)
policies = spec_policies(view)
print(warm(view, policies, a_priori_map(spec, 0))["path"])  # a whole assessment on the probabilistic belief, from the start
world = DeliveryWorld(spec, policies)
world.reset(3)
est = PositionEstimator(1, 1, 0.5, 50, 50)
est.update(2.2, 1.1, True)
print(sorted(m for m in sys.modules if m.split(".")[0] in {LAB!r} and sys.modules[m] is not None))
"""


@pytest.mark.parametrize("path", ["numpy", "auto"])
def test_the_companion_sitl_and_gcs_run_without_the_lab_packages(path):
    out = subprocess.run([PYTHON, "-c", ONBOARD], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={"PATH": "/usr/bin:/bin", "MAVLINK20": "1", "ETGOA_ROLLOUTS": path})
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.split("\n")
    assert lines[0] in ("numpy", "compiled") and (path == "auto") == (lines[0] == "compiled")
    assert lines[1] == "[]"


def test_a_tool_that_needs_the_lab_names_its_extra():
    code = ("import sys; sys.modules['scipy'] = None; sys.modules['matplotlib'] = None\n"
            "from etgoa.cli import main; sys.exit(main(['experiment', 'performance', '--episodes', '1']))")
    out = subprocess.run([PYTHON, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "pip install 'etgoa[lab]'" in out.stderr, out.stderr


def test_the_position_filter_is_filterpys():
    kalman = pytest.importorskip("filterpy.kalman")
    from companion.position import KalmanFilter

    for seed in range(20):
        runs = []
        for cls in (kalman.KalmanFilter, KalmanFilter):
            kf = cls(dim_x=2, dim_z=2)
            kf.x, kf.F, kf.H, kf.P, kf.Q = np.array([3.0, 4.0]), np.eye(2), np.eye(2), np.eye(2) * 1e-9, np.eye(2)
            rng, out = np.random.default_rng(seed), []
            for _ in range(40):
                kf.predict()
                kf.update(rng.normal(5, 2, 2), R=np.eye(2) * rng.uniform(0.1, 4))
                out.append(np.concatenate([kf.x, kf.P.ravel()]))
            runs.append(np.array(out))
        assert np.array_equal(*runs)


def test_groups_and_rates_are_scipys():
    sparse = pytest.importorskip("scipy.sparse")
    from scipy.sparse.csgraph import connected_components
    from scipy.signal import fftconvolve
    from scipy.spatial import cKDTree

    from companion.map_belief import _convolve_same
    from companion.map_samples import hazard_groups

    rng = np.random.default_rng(0)
    kernel = (np.hypot(*np.meshgrid(np.arange(-7, 8), np.arange(-7, 8), indexing="ij")) <= 7).astype(float)
    for t in range(100):
        K = int(rng.integers(1, 150))
        h = np.column_stack([rng.integers(0, 50, K), rng.integers(0, 50, K), np.full(K, 2.0),
                             rng.integers(0, 2, K)]).astype(float)
        if t % 2:
            h[:, :2] += rng.uniform(-0.5, 0.5, (K, 2))
        pairs = cKDTree(h[:, :2]).query_pairs(4.0, output_type="ndarray")
        graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(K, K))
        assert np.array_equal(connected_components(graph, directed=False)[1], hazard_groups(h, 4.0))
        counts = rng.poisson(0.05, (50, 50)).astype(float)
        assert np.array_equal(np.rint(fftconvolve(counts, kernel, mode="same")), np.rint(_convolve_same(counts, kernel)))
