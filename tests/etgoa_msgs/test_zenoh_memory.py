"""A subscriber's memory stays flat while publishers come and go (a fleet's companions, episode
after episode): zenoh's shared-memory transport optimisation, on by default in 1.x, made every
receiver map and keep a 16 MiB pool per publisher process that ever sent it a message over 3 KiB
(eclipse-zenoh/zenoh#2787); etgoa_msgs.zenoh_config turns it off. Real router, real processes."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from etgoa_msgs.zenoh_config import embedded_router, make_config
from tests.support import ROOT

pytestmark = pytest.mark.integration

SUBSCRIBER = """import sys, time
from etgoa_msgs.zenoh_config import make_config, open_session
s = open_session(make_config("client", connect=[sys.argv[1]]))
got = []
sub = s.declare_subscriber("etgoa/**", lambda sample: got.append(len(sample.payload.to_bytes())))
print("ready", flush=True)
for line in sys.stdin:
    print(len(got), flush=True)
s.close()
"""
PUBLISHER = """import sys, time
from etgoa_msgs.zenoh_config import make_config, open_session
s = open_session(make_config("client", connect=[sys.argv[1]]))
p = s.declare_publisher("etgoa/rover1/belief")
time.sleep(0.5)  # the subscriber's interest reaches us
for _ in range(60):
    p.put("x" * 6000)  # a belief map's size
    time.sleep(0.005)
time.sleep(0.3)
s.close()
"""


def _rss_mb(pid: int) -> float:
    return int(open(f"/proc/{pid}/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_publishers_that_come_and_go_leave_the_subscriber_flat():
    assert make_config("peer").get_json("transport/shared_memory/transport_optimization/enabled") == "false"
    router = embedded_router()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, router.endpoint], cwd=ROOT, env=env, text=True,
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert sub.stdout.readline().strip() == "ready"
        received, sizes = 0, []
        for _ in range(4):
            subprocess.run([sys.executable, "-c", PUBLISHER, router.endpoint], cwd=ROOT, env=env, check=True,
                           timeout=60)
            time.sleep(0.3)
            sub.stdin.write("?\n")
            sub.stdin.flush()
            received = int(sub.stdout.readline())
            sizes.append(_rss_mb(sub.pid))
        assert received >= 200  # the messages did arrive (most of 4 x 60)
        # before the fix: +19 MB per publisher after the first (16 MiB pool + 1.25 MiB metadata mapped)
        assert sizes[-1] - sizes[0] < 6.0, sizes
    finally:
        sub.kill()
        sub.wait(10)
        router.close()
