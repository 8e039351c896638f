"""The always-on companion under a flaky radio: one `etgoa companion --service` process across three
missions (a SITL restarted between them) whose link is cut again and again mid-mission, and the
link-restart budget (--max-restarts) with its backoff.

The radio is a UDP proxy between the SITL and the companion; a cut drops everything both ways.
The SITL runs in lockstep, so a mission waits through each cut and must end exactly as it does
uncut (delivered at A1 after step 75 on this seed): a lost link costs time, never the decision.
CI cuts 4 times for 5 s; `ETGOA_CAMPAIGN=1` (scripts/campaign) cuts 10 times for 5-60 s (seeded).
"""
import os
import random
import re
import threading
import time
from datetime import datetime

import pytest

from etgoa_msgs.mavlink import etgoa as mav
from tests.support.e2e import free_port, paper_demo, wait_for
from tests.support.udp_proxy import Faults, UdpProxy

FULL = bool(os.environ.get("ETGOA_CAMPAIGN"))
pytestmark = [pytest.mark.integration, pytest.mark.timeout(1800 if FULL else 300)]  # full: ~10 min of cuts
DEMO = paper_demo()
SEED = 8  # demo.toml: delivered at A1 after step 75
DELIVERED = "outcome: delivered at A1 after step 75"
MISSIONS = 3


def _cut_plan() -> list[list[tuple[int, float]]]:
    """Per mission, the (step, seconds) of each cut: the link goes when the vehicle reports that step."""
    rng = random.Random(2026)
    n, durations = (10, (5.0, 60.0)) if FULL else (4, (5.0, 5.0))
    plan: list[list[tuple[int, float]]] = [[] for _ in range(MISSIONS)]
    for i in range(n):
        plan[i % MISSIONS].append((0, rng.uniform(*durations)))
    for cuts in plan:  # spread over the mission's 75 steps, in order
        steps = sorted(rng.sample(range(5, 70), len(cuts)))
        cuts[:] = [(s, d) for s, (_, d) in zip(steps, cuts)]
    return plan


class Radio:
    """Cuts the proxy when the vehicle's ETGOA_SENSOR reaches the next planned step; restores it later."""

    def __init__(self):
        self.parser = mav.MAVLink(None, 255, 0)
        self.parser.robust_parsing = True
        self.proxy: UdpProxy | None = None
        self.cuts: list[tuple[int, float]] = []
        self.done: list[tuple[int, float]] = []
        self.lock = threading.Lock()

    def plan(self, cuts) -> None:
        with self.lock:
            self.cuts = list(cuts)

    def tap(self, data: bytes) -> None:
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001  (the proxy goes on whatever it sees)
            return
        for m in msgs:
            if m.get_type() != "ETGOA_SENSOR":
                continue
            with self.lock:
                if self.cuts and not self.proxy.cut.is_set() and m.step >= self.cuts[0][0]:
                    step, seconds = self.cuts.pop(0)
                    self.proxy.cut.set()
                    self.done.append((step, seconds))
                    threading.Timer(seconds, self.proxy.cut.clear).start()


def test_the_service_survives_repeated_link_cuts_across_three_missions(procs, tmp_path):
    onboard, gcs_port = free_port(), free_port()
    radio = Radio()
    radio.proxy = proxy = UdpProxy(onboard, Faults(), tap=radio.tap)
    log = tmp_path / "companion.log"
    companion = procs.companion(DEMO, onboard, "rover1", "--no-feed", "--service", "--log-file", log, seed=SEED)
    plan = _cut_plan()
    try:
        for i, cuts in enumerate(plan):
            radio.plan(cuts)
            sitl = procs.sitl(DEMO, proxy.port, gcs_port, "--lockstep", "--speedup", 0, seed=SEED, name=f"sitl{i}")
            budget = 90 + sum(d for _, d in cuts) * 1.5
            wait_for(lambda: log.exists() and log.read_text().count("outcome: ") == i + 1, budget,
                     f"mission {i + 1}'s outcome")
            assert not radio.cuts, f"mission {i + 1} ended before its cuts at steps {radio.cuts}"
            assert companion.alive(), companion.output()
            sitl.kill()  # the next mission is a new boot
            time.sleep(3.0)
        text = log.read_text()
        assert text.count(DELIVERED) == MISSIONS, re.findall(r"outcome: .*", text)
        n = sum(len(c) for c in plan)
        assert len(radio.done) == n
        # every cut noticed and every return caught up with: one lost and one restored per cut
        assert text.count("event link_lost") == n and text.count("event link_restored") == n, \
            re.findall(r"event link_\w+", text)
        assert "reconnecting in" not in text  # the process and its link lived through every cut
        assert companion.alive()
    finally:
        proxy.close()
    assert companion.stop() == 0


def test_max_restarts_gives_up_after_its_budget_with_a_doubling_backoff(procs, tmp_path):
    log = tmp_path / "companion.log"
    companion = procs.companion(DEMO, free_port(), "rover1", "--no-feed", "--service", "--wait", 1,
                                "--max-restarts", 2, "--log-file", log)  # no vehicle there, ever
    assert companion.wait(60) == 1, companion.output()
    text = log.read_text()
    assert "reconnecting in 1 s (restart 1 of 2)" in text and "reconnecting in 2 s (restart 2 of 2)" in text, text
    assert "giving up after 2 restarts (--max-restarts 2)" in text
    # the log's clock stamps: the waits between failed attempts double (backoff plus the 1 s --wait)
    stamps = [datetime.strptime(m, "%Y-%m-%d %H:%M:%S,%f").timestamp()
              for m in re.findall(r"^(\S+ \S+) companion WARNING link failed", text, re.M)]
    assert len(stamps) == 3, text
    assert stamps[1] - stamps[0] >= 1.0 + 1.0 and stamps[2] - stamps[1] >= 2.0 + 1.0, stamps
