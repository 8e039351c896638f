"""The default demo shows what the project does: a surprise, a re-assessment on it, a goal change.

`scripts/demo` with no arguments runs `etgoa run` with the arguments it names (the demo spec and its
episode seed); the in-process episode decides as the lockstep run does
(tests/e2e/test_e2e_transport_equivalence.py), on either rollout path, and the real run is checked
too (about 15 s).
"""
from __future__ import annotations

import json
import re
import shlex
import subprocess

import pytest

from companion.rollout_kernel import AVAILABLE
from etgoa.experiments.inprocess_episode import run_episode
from mission_specs import load_spec
from mission_specs.model.policies import spec_policies
from tests.support import PYTHON, ROOT


def demo_arguments() -> list[str]:
    """What `scripts/demo` hands `etgoa run` when given no arguments."""
    m = re.search(r"^\s*set -- (.+)$", (ROOT / "scripts" / "demo").read_text(), re.M)
    assert m, "scripts/demo names no default arguments"
    return shlex.split(m.group(1))


def demo_spec_and_seed() -> tuple:
    args = demo_arguments()
    seed = int(args[args.index("--seed") + 1]) if "--seed" in args else 0
    return ROOT / args[0], seed


def shows_the_mechanism(assessments: list[tuple[int, str, str, str | None]]) -> None:
    """(step, trigger, chosen, previous) per assessment: after the initial one, the first re-assessment
    is on a surprise and changes the goal."""
    assert assessments[0][1] == "initial", assessments
    step, trigger, chosen, previous = assessments[1]
    assert trigger == "surprise" and chosen != previous, assessments


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_the_demo_episode_surprises_reassesses_and_changes_goal(path, monkeypatch):
    if path == "compiled" and not AVAILABLE:
        pytest.skip("numba is not installed: no compiled path")
    monkeypatch.setenv("ETGOA_ROLLOUTS", path)
    path, seed = demo_spec_and_seed()
    spec = load_spec(path)
    res = run_episode(spec, spec_policies(spec), spec.assessment.strategy, seed)
    names = [g.name for g in spec.goals]
    shows_the_mechanism([(a.step, a.trigger, names[a.chosen], None if a.previous is None else names[a.previous])
                         for a in res.assessments])
    assert res.delivered


@pytest.mark.integration
def test_the_demo_run_shows_it_over_mavlink(tmp_path):
    out = tmp_path / "run"
    done = subprocess.run([PYTHON, "-m", "etgoa.cli", "run", *demo_arguments(), "--no-view", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "outcome: delivered" in done.stdout, done.stdout
    recs = [json.loads(line) for line in (out / "assessments.jsonl").read_text().splitlines()]
    shows_the_mechanism([(r["step"], r["trigger"], r["chosen"], r["previous"]) for r in recs])
