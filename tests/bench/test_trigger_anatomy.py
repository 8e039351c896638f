"""bench.trigger_anatomy reads training seeds only, and its figures come from the episodes it ran."""
import os
import re
import subprocess
import sys

import pytest

from etgoa.experiments.population import REPORTED_SEED, held_out_seeds, shipped_populations

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench.trigger_anatomy", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_the_held_out_seeds_are_every_shipped_populations_test_seed_and_the_reported_one():
    pops = shipped_populations()
    assert len(pops) >= 2
    assert set(held_out_seeds()) == {p.test.seed for p in pops} | {REPORTED_SEED}
    assert not {p.training.seed for p in pops} & set(held_out_seeds())


@pytest.mark.parametrize("seed", sorted(held_out_seeds()))
def test_a_test_seed_is_refused_in_one_line(seed):
    p = _run("--seed", str(seed), "--episodes", "1")
    assert p.returncode == 2
    line = p.stderr.strip().splitlines()[-1]
    assert f"--seed {seed} is a test seed ({held_out_seeds()[seed]})" in line, line


def test_a_short_run_counts_what_fired():
    p = _run("--seed", "11", "--episodes", "3")
    assert p.returncode == 0, p.stderr
    # both strategies ran the same 3 episodes and each made at least its initial assessment
    for name in ("ET-GOA", "periodic every 10"):
        m = re.search(rf"^{name}: (\d+) of 3 delivered", p.stdout, re.M)
        assert m and 0 <= int(m.group(1)) <= 3, p.stdout
    assert len(re.findall(r"^  initial   1\.00 an episode, steps 0/0/0", p.stdout, re.M)) == 2, p.stdout
    ratio = float(re.search(r"assessment CPU ratio ([0-9.]+)", p.stdout).group(1))
    assert 0 < ratio < 5
