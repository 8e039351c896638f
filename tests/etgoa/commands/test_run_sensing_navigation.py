"""`etgoa run --navigation` and `--sensing obstacle`: both processes are told, the record says so, and
replay applies the record's navigation (or refuses, in one line, to rebuild range-sensed steps)."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from mission_specs import load_spec
from mission_specs.model.policies import spec_policies
from tests.support import ROOT

pytestmark = pytest.mark.integration
ETGOA = [sys.executable, "-m", "etgoa.cli"]
ENV = dict(os.environ, MAVLINK20="1")


def etgoa(*args, timeout=240):
    return subprocess.run(ETGOA + [str(a) for a in args], capture_output=True, text=True, env=ENV, timeout=timeout)


def _decisions(spec, policies, seed):
    ep = run_episode(spec, policies, "etgoa", seed)
    return [(a.step, a.chosen) for a in ep.assessments]


@pytest.fixture(scope="module")
def telling_seed():
    """The first demo seed whose decisions, with the rover driving straight lines, differ between an agent
    that models the lines and one that models the grid policy: found, not pinned, so that the replay below
    (the run's observations, the record's navigation or not) can only agree if the run really drove and
    modelled lines, and can only disagree without it because the model's navigation matters on that seed
    (a seed that differed only by what the truth drove would replay alike either way)."""
    spec = load_spec(ROOT / "mission_specs" / "demo.toml")
    lines = dataclasses.replace(spec.truth_vehicle, navigation="straight")
    straight = dataclasses.replace(spec, vehicle=dataclasses.replace(spec.vehicle, navigation="straight"),
                                   truth=lines)
    grid_model = dataclasses.replace(spec, truth=lines)
    policies = spec_policies(spec)
    for seed in range(30):
        want = _decisions(straight, policies, seed)
        if _decisions(grid_model, policies, seed) != want:
            return seed, want
    pytest.fail("no demo seed of 30 decides differently, driving straight, when the model drives the grid policy")


def test_navigation_reaches_both_processes_and_replay_applies_it(telling_seed, tmp_path):
    seed, want = telling_seed
    out = tmp_path / "run"
    res = etgoa("run", "demo", "--seed", seed, "--navigation", "straight", "--out", out, "--no-view",
                "--speedup", "20")
    assert res.returncode == 0, res.stderr[-2000:]
    meta = json.loads((out / "run.json").read_text())
    assert meta["navigation"] == "straight" and meta["sensing"] == "etgoa"
    for source in ("mcap", "files"):
        r = json.loads(etgoa("replay", out, "--json", "--source", source).stdout)
        assert r["differences"] == [] and len(r["recorded"]) >= 1, (source, r["differences"])
    # lockstep: the SITL drove the lines the in-process truth drives, so the run decided as in-process
    assert [d["step"] for d in r["recorded"]] == [step for step, _ in want]
    # without the record's navigation the replay models the grid policy, and disagrees
    meta.pop("navigation")
    (out / "run.json").write_text(json.dumps(meta))
    r = json.loads(etgoa("replay", out, "--json", "--source", "files").stdout)
    assert r["differences"], r["replayed"]


def test_obstacle_sensing_run_sends_ranges_and_replay_refuses_in_one_line(tmp_path):
    out = tmp_path / "run"
    res = etgoa("run", "demo", "--seed", 6, "--sensing", "obstacle", "--out", out, "--no-view", "--speedup", "20")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "outcome:" in res.stdout
    assert json.loads((out / "run.json").read_text())["sensing"] == "obstacle"
    frames = etgoa("tlog", out / "sitl.tlog", "--types", "OBSTACLE_DISTANCE")
    assert frames.returncode == 0 and frames.stdout.count("OBSTACLE_DISTANCE") >= 10, frames.stderr
    rep = etgoa("replay", out)
    assert rep.returncode == 2 and rep.stderr.count("\n") == 1 and "--sensing obstacle" in rep.stderr, rep.stderr
