"""`etgoa sitl` command line: errors are reported, not raised; SIGTERM stops it cleanly."""
import signal
import subprocess
import sys

import pytest

from tests.support import DEMO
from tests.support import ROOT as REPO
from tests.support.sitl import Client

pytestmark = pytest.mark.integration


def run(*args):
    return subprocess.run([sys.executable, "-m", "sitl_sim", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=60)


def test_cli_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[world]\nsize = [2, 2]\n")
    out = run(bad)
    assert out.returncode == 2 and "bad.toml" in out.stderr and "world" in out.stderr
    assert run(tmp_path / "missing.toml").returncode == 2
    out = run(DEMO, "--gcs", "none", "--companion", "none")
    assert out.returncode == 2 and "no links" in out.stderr
    out = run(DEMO, "--gcs", "ftp:127.0.0.1:5")  # (tcp: is a link now: tests/e2e/test_e2e_links.py)
    assert out.returncode == 2 and "--gcs ftp:127.0.0.1:5" in out.stderr and "tcp:HOST:PORT" in out.stderr
    out = run(DEMO, "--out", "udpout:127.0.0.1")
    assert out.returncode == 2 and "--out udpout:127.0.0.1" in out.stderr
    assert run(DEMO, "--sysid", 0).returncode == 2
    out = run("--help")
    assert out.returncode == 0 and "--lockstep" in out.stdout and "--signing-key" in out.stdout


def test_udpin_link_and_clean_stop(tmp_path):
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "sitl_sim", str(DEMO), "--gcs", f"udpin:127.0.0.1:{port}",
                             "--companion", "none"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "ready" in proc.stdout.readline()
        c = Client()
        c.peer = ("127.0.0.1", port)  # the vehicle listens; it answers where we send from
        c.heartbeat()
        assert c.param_get("SYSID_THISMAV").param_value == 1
        c.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "stopped:" in err
