"""bench.trigger_anatomy reads training seeds only, and its figures come from the episodes it ran."""
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench.trigger_anatomy", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("seed", ["7001", "42"])
def test_a_test_seed_is_refused_in_one_line(seed):
    p = _run("--seed", seed, "--episodes", "1")
    assert p.returncode == 2
    assert f"--seed {seed} is a test seed" in p.stderr.strip().splitlines()[-1]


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
