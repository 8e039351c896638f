"""The companion loads the belief's prior file (--prior, default the spec's: the shipped fitted one) and says
in one log line which file and what it was fitted on."""
import subprocess

from tests.support import DYNAMIC, PYTHON, ROOT


def _companion(*flags, port: int) -> subprocess.CompletedProcess:
    # no autopilot answers: the companion logs its start-up and stops after --wait
    return subprocess.run([PYTHON, "-m", "etgoa.cli", "companion", str(DYNAMIC), "--no-feed", "--wait", "0.5",
                           "--connect", f"udpin:127.0.0.1:{port}", *flags], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env={"MAVLINK20": "1", "PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_the_companion_logs_the_prior_file_it_loaded_and_its_provenance():
    out = _companion(port=14931)
    lines = [ln for ln in out.stderr.splitlines() if "belief prior" in ln]
    assert len(lines) == 1, out.stderr
    assert "mission_specs/priors/shipped.toml (fitted on mission_specs/populations/shipped.toml training seed 11" \
        in lines[0]
    hand = _companion("--prior", "hand_set", port=14932)
    assert any("priors/hand_set.toml (hand-set" in ln for ln in hand.stderr.splitlines()), hand.stderr


def test_a_bad_prior_flag_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[prior]\nrelocate = 3\n")
    out = _companion("--prior", str(bad), port=14933)
    assert out.returncode == 2
    assert out.stderr.strip() == f"etgoa companion: --prior: {bad}: prior.relocate: must be >= 0 and <= 1, got 3"
