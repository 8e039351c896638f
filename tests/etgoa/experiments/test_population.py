"""Mission populations: the reader's one-line errors, the weighted figures, and a tiny population run."""
from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from etgoa.experiments.population import PopulationError, read_population
from etgoa.experiments.weighted_calibration import weighted_calibration
from etgoa.experiments.calibration import calibration
from tests.support import PYTHON, ROOT

SHIPPED = ROOT / "mission_specs" / "populations" / "shipped.toml"

GOOD = """
[training]
seed = 11
episodes = 3
[test]
seed = 12
episodes = 2
[[specs]]
spec = "experiment1_static"
weight = 3
[[specs]]
spec = "experiment1_dynamic"
"""


def write(tmp_path, text, name="pop.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_shipped_population_reads_with_disjoint_seeds():
    pop = read_population(SHIPPED)
    assert len(pop.members) == 6 and math.isclose(sum(m.weight for m in pop.members), 1.0)
    assert not set(pop.training.episode_seeds) & set(pop.test.episode_seeds)
    assert all(m.path.exists() for m in pop.members)


def test_weights_are_normalised_and_a_spec_beside_the_file_is_found(tmp_path):
    (tmp_path / "mine.toml").write_text((ROOT / "mission_specs" / "demo.toml").read_text())
    pop = read_population(write(tmp_path, GOOD + '[[specs]]\nspec = "mine.toml"\nweight = 4\n'))
    assert [round(m.weight, 3) for m in pop.members] == [0.375, 0.125, 0.5]
    assert pop.members[2].path == tmp_path / "mine.toml"
    assert pop.seeds("test").episode_seeds == [12 * 1_000_003, 12 * 1_000_003 + 1]


@pytest.mark.parametrize("text, field", [
    (GOOD.replace("weight = 3", "weight = 0"), "specs[0].weight"),
    (GOOD.replace("weight = 3", 'weight = "a"'), "specs[0].weight"),
    (GOOD.replace('"experiment1_dynamic"', '"no_such_spec"'), "specs[1].spec"),
    (GOOD.replace('"experiment1_dynamic"', '"experiment1_static"'), "specs[1].spec"),
    (GOOD.replace("seed = 12", "seed = 11"), "test.seed"),
    (GOOD.replace("seed = 12", "seed = -1"), "test.seed"),
    (GOOD.replace("episodes = 3", "episodes = 0"), "training.episodes"),
    (GOOD.replace("[test]\nseed = 12\nepisodes = 2\n", ""), "[test]"),
    (GOOD + "[extra]\n", "extra"),
    (GOOD.replace("weight = 3", "weight = 3\nwieght = 2"), "specs[0].wieght"),
    ("[training\n", "not TOML"),
    ("[training]\nseed = 1\nepisodes = 1\n[test]\nseed = 2\nepisodes = 1\n", "specs"),
])
def test_a_bad_population_is_one_line_naming_file_and_field(tmp_path, text, field):
    p = write(tmp_path, text)
    with pytest.raises(PopulationError) as e:
        read_population(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{p}: ") and field in msg, msg


def test_equal_weights_give_the_unweighted_figures():
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 1, 400)
    y = rng.uniform(0, 1, 400) < p ** 1.3
    a, b = weighted_calibration(p, y), calibration(p, y)
    assert a["ece"] == pytest.approx(b["ece"]) and a["brier"] == pytest.approx(b["brier"])
    assert a["spiegelhalter_z"] == pytest.approx(b["spiegelhalter_z"])
    assert [r["n"] for r in a["table"]] == [r["n"] for r in b["table"]]
    assert a["n_eff"] == pytest.approx(400)


def test_weights_count_missions_at_their_frequency():
    # spec A: 100 records at 0.8, all delivered; spec B: 10 records at 0.8, none delivered. Weighted 1:1
    # per spec, the pooled rate is 0.5 whatever the record counts
    p = [0.8] * 110
    y = [True] * 100 + [False] * 10
    w = [0.5 / 100] * 100 + [0.5 / 10] * 10
    s = weighted_calibration(p, y, w)
    assert s["observed"] == pytest.approx(0.5) and s["ece"] == pytest.approx(0.3)
    assert s["n"] == 110 and s["n_eff"] == pytest.approx(1 / (100 * 0.005 ** 2 + 10 * 0.05 ** 2))
    assert s["citl_z"] < -3  # predicted 0.8, delivered 0.5 in the large


def test_citl_z_sees_what_spiegelhalter_misses():
    # predictions near 0.5 carry little weight in Spiegelhalter's z (1 - 2p near 0, of either sign); 0.5
    # predicted and 0.75 delivered is far off in the large all the same
    p = [0.45] * 200 + [0.55] * 200
    y = ([True] * 150 + [False] * 50) * 2
    s = weighted_calibration(p, y)
    assert abs(s["spiegelhalter_z"]) < 3 and s["citl_z"] == pytest.approx(100 / 99 ** 0.5)


def test_a_tiny_population_run_writes_pooled_per_spec_and_subgroup_figures(tmp_path):
    pop = write(tmp_path, GOOD)
    out = tmp_path / "out"
    done = subprocess.run([PYTHON, "-m", "etgoa.cli", "experiment", "calibration", "--population", str(pop),
                           "--at", "0,15", "--no-progress", "--out", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    res = json.loads((out / "results.json").read_text())
    assert res["split"] == "test" and res["seed"] == 12 and res["episodes"] == 2
    ps = res["population_summary"]
    assert ps["pooled"]["0"]["n"] == 4 and set(ps["per_spec"]) == {"experiment1_static", "experiment1_dynamic"}
    assert {"map contradicted", "dust seen"} <= set(ps["subgroups"])
    assert all(r["received"] for r in res["records"])
    for name in ("reliability-pooled.png", "reliability-map-contradicted.png", "reliability-experiment1_static.png",
                 "report.md", "calibration.csv"):
        assert (out / name).stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "## Pooled" in report and "CITL z" in report and "## Subgroups" in report


def test_a_bad_population_file_stops_the_command_with_one_line(tmp_path):
    pop = write(tmp_path, GOOD.replace("weight = 3", "weight = -1"))
    done = subprocess.run([PYTHON, "-m", "etgoa.cli", "experiment", "calibration", "--population", str(pop),
                           "--no-progress", "--out", str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and done.stderr.strip().count("\n") == 0 and "specs[0].weight" in done.stderr
