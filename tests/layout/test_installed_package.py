"""The product as a user installs it: a wheel, installed non-editable, run from outside the clone.

The fresh venv takes its third-party packages from the suite's own venv through a path line
(so the test needs no network), but our packages only from the wheel: a module found by
walking up from `__file__`, or a spec looked up beside the source tree, fails here.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv

import pytest

from tests.support import ROOT

pytestmark = pytest.mark.integration


def run(cmd, cwd, timeout=300, **kw):
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, **kw)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("installed")
    src = tmp / "src"  # a copy of the project, so the build leaves nothing in the clone
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "out", "tests", "__pycache__",
                                                             "*.egg-info", "build", ".hypothesis"))
    wheel = run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                 str(tmp / "dist"), str(src)], cwd=tmp)
    assert wheel.returncode == 0, wheel.stderr[-3000:]
    (whl,) = (tmp / "dist").glob("etgoa-*.whl")
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    purelib = run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp).stdout.strip()
    # third-party packages from the suite's venv; a plain path line runs none of its .pth files,
    # so the clone's editable install does not leak in
    with open(os.path.join(purelib, "suite_deps.pth"), "w") as f:
        f.write(sysconfig.get_paths()["purelib"] + "\n")
    inst = run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", "--no-index",
                str(whl)], cwd=tmp)
    assert inst.returncode == 0, inst.stderr[-3000:]
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["ETGOA_CACHE"] = str(tmp / "cache")
    env["PATH"] = f"{env_dir / 'bin'}:{env['PATH']}"
    return env_dir / "bin", elsewhere, env


def test_our_packages_come_from_the_wheel(installed):
    bin_dir, cwd, env = installed
    out = run([str(bin_dir / "python"), "-c", "import companion, sitl_sim, etgoa, mission_specs;"
               "print(companion.__file__, sitl_sim.__file__, etgoa.__file__, mission_specs.__file__)"], cwd, env=env)
    assert out.returncode == 0, out.stderr
    for path in out.stdout.split():
        assert str(bin_dir.parent) in path and str(ROOT) not in path, path


def test_validate_finds_shipped_specs_by_name(installed):
    bin_dir, cwd, env = installed
    out = run([str(bin_dir / "etgoa"), "validate", "demo", "experiment1_static", "experiment2_easy_hard_easy"],
              cwd, env=env)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count("OK ") == 3


def test_the_shipped_population_comes_with_the_wheel_and_is_found_by_name(installed):
    bin_dir, cwd, env = installed
    out = run([str(bin_dir / "python"), "-c", "from etgoa.experiments.population import read_population;"
               "p = read_population('shipped'); print(p.path, len(p.members))"], cwd, env=env)
    assert out.returncode == 0, out.stderr
    path, n = out.stdout.split()
    assert str(bin_dir.parent) in path and int(n) == 6, out.stdout


def test_experiment_runs_with_the_shipped_specs(installed):
    bin_dir, cwd, env = installed
    out = run([str(bin_dir / "etgoa"), "experiment", "performance", "--episodes", "2", "--calibration-episodes", "0",
               "--out", "exp"], cwd, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert (cwd / "exp" / "results.json").exists() and (cwd / "exp" / "report.md").exists()


def test_the_main_job_runs_the_demo_by_name(installed):
    bin_dir, cwd, env = installed
    out = run([str(bin_dir / "etgoa"), "run", "demo", "--no-view", "--out", "run"], cwd, env=env, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "outcome: delivered" in out.stdout, out.stdout[-2000:]
