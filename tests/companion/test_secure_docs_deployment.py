"""docs/feed.md's secured deployment, run as written: its openssl commands, its router.json5 and
rover1.json5 (address, port and passwords filled in as a site would), a real router session from
the router file, a real companion and a real `etgoa gcs` each given only its file; and `--sensing
zenoh` under that ACL, and under the same ACL without the rule that lets detections reach the
companion, which must say so at start instead of flying blind."""
from __future__ import annotations

import json
import logging
import re
import shutil
import subprocess
import threading

import pytest
import zenoh

from companion.sensing.perception import PerceptionSensing
from etgoa_msgs.ports import free_tcp_endpoint
from etgoa_msgs.zenoh_config import make_config
from mission_specs.model.agent_view import AgentView
from mission_specs import load_spec
from tests.support import ROOT
from tests.support.e2e import DEMO, free_port, wait_for

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")]
DOCS = (ROOT / "docs" / "feed.md").read_text()
PASSWORDS = {"rover1": "rover1-secret", "gcs": "gcs-secret"}


def _block(start: str) -> str:
    m = re.search(r"```(?:json5)?\n(" + re.escape(start) + r".*?)```", DOCS, re.S)
    assert m, f"docs/feed.md lost its block starting {start!r}"
    return m.group(1)


@pytest.fixture
def site(tmp_path):
    """The documented files in one folder, the site's router address being 127.0.0.1:PORT."""
    endpoint = free_tcp_endpoint().replace("tcp/", "tls/")
    address = endpoint.removeprefix("tls/")
    certs = _block("openssl req -x509").replace("10.0.0.5", "127.0.0.1")
    run = subprocess.run(["bash", "-e", "-c", certs], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    (tmp_path / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in PASSWORDS.items()))
    router = _block("// router.json5").replace("10.0.0.5:7447", address)
    (tmp_path / "router.json5").write_text(router)
    rover = _block("// rover1.json5").replace("10.0.0.5:7447", address)
    (tmp_path / "rover1.json5").write_text(rover.replace('password: "..."', f'password: "{PASSWORDS["rover1"]}"'))
    # "gcs.json5 the same with user gcs"
    (tmp_path / "gcs.json5").write_text(rover.replace('user: "rover1"', 'user: "gcs"')
                                        .replace('password: "..."', f'password: "{PASSWORDS["gcs"]}"'))
    return tmp_path


def _router(path):
    return zenoh.open(make_config(None, None, None, base_file=str(path)))  # names in it read beside it, as documented


def test_the_documented_deployment_carries_a_companion_to_a_gcs(site, procs):
    router = _router(site / "router.json5")
    try:
        onboard, gcs_port = free_port(), free_port()
        gcs = procs.start("gcs", "gcs", "--zenoh-config", site / "gcs.json5", "--json")
        procs.start("companion", "companion", DEMO, "--connect", f"udpin:127.0.0.1:{onboard}", "--vehicle-id",
                    "rover1", "--seed", 8, "--zenoh-config", site / "rover1.json5")
        procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 20, seed=8)

        def records():
            out = []
            for line in gcs.output().splitlines():
                try:
                    out.append(json.loads(line))
                except ValueError:
                    pass
            return out
        wait_for(lambda: any(r.get("vehicle") == "rover1" and r.get("channel") == "assessment" for r in records()),
                 90, "rover1's assessment at the gcs, through the secured router")
    finally:
        router.close()


@pytest.mark.parametrize("senses", [True, False])
def test_sensing_zenoh_reports_at_start_when_the_acl_keeps_detections_away(site, senses, caplog):
    router_text = (site / "router.json5").read_text()
    if not senses:  # the same ACL as the docs', less the rule for --sensing zenoh
        router_text = router_text.replace('"rover1 is asked", "rover1 senses"', '"rover1 is asked"')
        assert '"rover1 senses"]' not in router_text
        (site / "router.json5").write_text(router_text)
    router = _router(site / "router.json5")
    perception = zenoh.open(make_config(None, None, None, base_file=str(site / "rover1.json5")))  # the rover's perception process
    view = AgentView.of(load_spec(DEMO))
    try:
        with caplog.at_level(logging.ERROR, logger="etgoa.companion"):
            sensing = PerceptionSensing(make_config(None, None, None, base_file=str(site / "rover1.json5")), view, "rover1")
        try:
            assert sensing.reachable is senses
            blocked = [r.getMessage() for r in caplog.records if "does not come back through the router" in r.getMessage()]
            assert bool(blocked) is not senses, blocked
            stop = threading.Event()
            payload = json.dumps({"schema": "etgoa.detections/1", "hazards": [
                {"kind": "crater", "x": 3.0, "y": 3.0, "r": 1.0}]}).encode()

            def publish():
                while not stop.wait(0.1):
                    perception.put("etgoa/rover1/detections", payload)
            t = threading.Thread(target=publish, daemon=True)
            t.start()
            try:
                if senses:
                    wait_for(lambda: sensing.received > 0, 10, "the perception's detections")
                else:
                    stop.wait(2.0)
                    assert sensing.received == 0  # what the start-up line warned of
                assert sensing.dropped == 0  # the probe is never counted as a bad detection
            finally:
                stop.set()
                t.join(2)
        finally:
            sensing.close()
    finally:
        perception.close()
        router.close()
