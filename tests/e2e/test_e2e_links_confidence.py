"""Confidence a ground station can graph: at each assessment the companion sends NAMED_VALUE_FLOAT
`conf_<goal>` for every goal and `conf` for the chosen one, and the vehicle relays them to its GCS link."""
import subprocess
import sys
import time

import pytest

from etgoa_msgs.ports import free_port
from tests.support import DEMO, ROOT
from tests.support.links import sitl_process
from tests.support.sitl import Client

pytestmark = pytest.mark.integration


def test_the_gcs_gets_a_named_float_per_goal_and_for_the_chosen_goal():
    gcs = Client()
    onboard = free_port()
    sitl = sitl_process(DEMO, "--speedup", 10, "--gcs", f"udpout:127.0.0.1:{gcs.port}",
                        "--companion", f"udpout:127.0.0.1:{onboard}", "--quiet")
    comp = subprocess.Popen([sys.executable, "-m", "etgoa.cli", "companion", str(DEMO), "--no-feed", "--quiet",
                             "--connect", f"udpin:127.0.0.1:{onboard}"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        batch = {}
        end = time.monotonic() + 40
        while "conf" not in batch and time.monotonic() < end:  # the first assessment's values, `conf` last
            m = gcs.wait("NAMED_VALUE_FLOAT", lambda m: m.get_srcComponent() == 191, timeout=end - time.monotonic())
            batch[m.name] = m
        assert set(batch) == {"conf_A1", "conf_A2", "conf_A3", "conf"}, sorted(batch)
        assert len({m.time_boot_ms for m in batch.values()}) == 1  # one assessment, one timestamp
        assert all(0.0 <= m.value <= 1.0 for m in batch.values())
        text = gcs.wait("STATUSTEXT", lambda m: m.get_srcComponent() == 191 and m.text.startswith("ETGOA A"))
        chosen = text.text.split()[1]  # "ETGOA A2 conf 1.00 ..."
        assert f"{batch['conf'].value:.2f}" == f"{batch['conf_' + chosen].value:.2f}" == text.text.split()[3]
    finally:
        comp.terminate()
        comp.wait(10)
        sitl.terminate()
        sitl.wait(10)
        gcs.close()
