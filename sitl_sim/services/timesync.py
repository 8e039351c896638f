"""TIMESYNC, vehicle side: a request (tc1 = 0) is answered with our clock in tc1 and the
requester's ts1 echoed, so the client can measure the round trip; answers are not ours."""
from __future__ import annotations

import time

from etgoa_msgs.mavlink import etgoa as dialect

MESSAGES = ("TIMESYNC",)


def answer(m, peer) -> list:
    if m.tc1 != 0:
        return []
    return [(dialect.MAVLink_timesync_message(time.monotonic_ns(), m.ts1), peer)]
