"""The same world on both sides: the companion reads ETGOA_SEED and ETGOA_SPEC_FP at connect and refuses
a vehicle that simulates another seed or another spec (one line, exit 2); `--seed auto` adopts the seed."""
import subprocess
import sys
import time

import pytest

from etgoa_msgs.mavlink.world_id import spec_fingerprint
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support import DEMO, ROOT, SPECS
from tests.support.links import sitl_process

pytestmark = pytest.mark.integration
STATIC = SPECS / "experiment1_static.toml"


def _pair(sitl_seed: int, spec, *companion_args):
    port = free_port()
    sitl = sitl_process(DEMO, "--companion", f"udpout:127.0.0.1:{port}", "--gcs", "none", "--seed", sitl_seed,
                        "--quiet")
    comp = subprocess.Popen([sys.executable, "-m", "etgoa.cli", "companion", str(spec), "--no-feed", "--quiet",
                             "--connect", f"udpin:127.0.0.1:{port}", *companion_args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return sitl, comp


def _finish(sitl, comp, timeout=40):
    try:
        _out, err = comp.communicate(timeout=timeout)
    finally:
        sitl.terminate()
        sitl.wait(10)
    return comp.returncode, err.strip().splitlines()


def test_the_fingerprint_fits_a_float32_and_tells_specs_apart():
    import numpy as np

    fp = spec_fingerprint(load_spec(DEMO))
    assert 0 <= fp < 2 ** 24 and int(np.float32(fp)) == fp
    assert fp != spec_fingerprint(load_spec(STATIC))


def test_a_seed_mismatch_is_refused_with_one_line_and_exit_2():
    code, lines = _finish(*_pair(3, DEMO, "--seed", "0"))
    assert code == 2 and len(lines) == 1, lines
    assert "episode seed 3" in lines[0] and "--seed 0" in lines[0] and "--seed auto" in lines[0]


def test_a_spec_mismatch_is_refused_with_one_line_and_exit_2():
    code, lines = _finish(*_pair(0, STATIC, "--seed", "0"))
    assert code == 2 and len(lines) == 1, lines
    assert "ETGOA_SPEC_FP" in lines[0] and str(spec_fingerprint(load_spec(DEMO))) in lines[0]


def test_seed_auto_adopts_the_vehicles_seed_with_a_notice():
    sitl, comp = _pair(3, DEMO, "--seed", "auto")
    time.sleep(0.1)
    try:
        end = time.monotonic() + 30
        line = ""
        while time.monotonic() < end and "adopting" not in line:
            line = comp.stderr.readline()
            if not line and comp.poll() is not None:
                break
        assert "adopting the vehicle's episode seed 3" in line, line
    finally:
        comp.terminate()
        _finish(sitl, comp)


def test_matching_seed_and_spec_pass_the_check():
    sitl, comp = _pair(3, DEMO, "--seed", "3")
    try:
        time.sleep(6)  # past the check: the companion is running the episode
        assert comp.poll() is None, comp.stderr.read()
    finally:
        comp.terminate()
        _finish(sitl, comp)
