"""The companion as an always-on service, with real SITL processes and a pymavlink ground station:
a clean stop on SIGINT/SIGTERM (summary, a "stopping" text, the vehicle left as --on-stop says),
and --service from a config file running two episodes back to back against a restarted SITL."""
import signal
import time

import pytest

from tests.support.e2e import AUTO, COMPANION_COMPID, free_port, paper_demo, wait_for

pytestmark = pytest.mark.integration
DEMO = paper_demo()
SEED = 8  # demo.toml: delivered at A1 after step 75
HOLD = 4


@pytest.mark.parametrize("sig, on_stop, left", [(signal.SIGTERM, "auto", "held"), (signal.SIGINT, "leave", "left as it is")])
def test_a_stop_signal_says_so_and_leaves_the_vehicle_as_the_policy_says(procs, mavgcs, sig, on_stop, left):
    onboard, gcs_port = free_port(), free_port()
    gcs = mavgcs(gcs_port)
    companion = procs.companion(DEMO, onboard, "rover1", "--no-feed", "--on-stop", on_stop, seed=SEED)
    procs.sitl(DEMO, onboard, gcs_port, "--speedup", 4, seed=SEED)  # real time: it drives on without us
    wait_for(lambda: any(m.custom_mode == AUTO and m.base_mode & 128 for m in gcs.of("HEARTBEAT", compid=1)),
             60, "the vehicle armed in AUTO by the companion")
    time.sleep(1.0)
    t = time.monotonic()
    companion.proc.send_signal(sig)
    assert companion.wait(15) == 0, companion.output()
    out = companion.output()
    assert f"outcome: stopped" in out and f"stopped by {sig.name}, vehicle {left}" in out, out
    wait_for(lambda: any(f"ETGOA companion stopping ({sig.name}): vehicle {left}" == x
                         for _, x in gcs.texts(COMPANION_COMPID, since=t)), 5, "the stopping text")
    # the vehicle as it was left, 1.5 s on: the first heartbeat after that (a window of one 1 Hz
    # heartbeat period, as this read before, can hold none when a beat is a few ms late)
    settled = time.monotonic() + 1.5
    beats = wait_for(lambda: gcs.of("HEARTBEAT", settled, compid=1), 10, "a vehicle heartbeat after the stop")
    assert beats[0].custom_mode == (HOLD if left == "held" else AUTO)


def test_service_from_a_config_file_runs_two_episodes_against_a_restarted_sitl(procs, tmp_path):
    onboard, gcs_port = free_port(), free_port()
    cfg = tmp_path / "companion.toml"
    log = tmp_path / "companion.log"
    cfg.write_text(f'connect = "udpin:127.0.0.1:{onboard}"\nseed = {SEED}\nservice = true\nno-feed = true\n'
                   f'log-file = "{log}"\nlog-max-mb = 1\nquiet = true\n')
    companion = procs.start("companion", "companion", DEMO, "--config", cfg)
    sitl = procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 0, seed=SEED)
    delivered = "outcome: delivered at A1 after step 75"
    wait_for(lambda: log.exists() and log.read_text().count(delivered) == 1, 90, "the first episode")
    assert companion.alive()
    sitl.kill()  # the next mission is a new boot, after a few seconds without a vehicle
    time.sleep(4.0)
    procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 0, seed=SEED, name="sitl2")
    wait_for(lambda: log.read_text().count(delivered) == 2, 90, "the second episode")
    assert companion.alive()
    assert companion.stop() == 0
    text = log.read_text()
    assert text.count(delivered) == 2  # one summary per episode in the rotated log
