"""docs/feed.md's certificate commands run as written from a fresh shell and give what the secured
router needs: a CA, and a router certificate it signed that names the router's address."""
from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from tests.support import ROOT

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")


def test_the_documented_openssl_commands_make_a_router_certificate_for_its_address(tmp_path):
    text = (ROOT / "docs" / "feed.md").read_text()
    block = re.search(r"```\n(openssl req -x509.*?)```", text, re.S)
    assert block, "docs/feed.md lost its openssl commands"
    (tmp_path / "certs.sh").write_text(block.group(1))
    run = subprocess.run(["bash", "-e", "certs.sh"], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    verify = subprocess.run(["openssl", "verify", "-CAfile", "ca.pem", "router.pem"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=30)
    assert verify.stdout.strip() == "router.pem: OK", verify.stdout + verify.stderr
    san = subprocess.run(["openssl", "x509", "-in", "router.pem", "-noout", "-ext", "subjectAltName"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=30).stdout
    assert "IP Address:10.0.0.5" in san  # the address the docs' clients dial
