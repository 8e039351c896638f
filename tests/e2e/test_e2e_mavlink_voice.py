"""What a ground station hears from the companion beyond its assessments, over real processes:
the confidence as NAMED_VALUE_FLOAT at a steady rate from the component id it was given, and the
streams it needs asked for (and named when they do not come)."""
from __future__ import annotations

import time

import pytest

from tests.support.e2e import DEMO, SilentOnUpload, free_port, wait_for

pytestmark = pytest.mark.integration


def test_confidence_at_a_steady_rate_from_the_component_id_given(procs, mavgcs):
    onboard, gcs_port = free_port(), free_port()
    gcs = mavgcs(gcs_port)
    comp = procs.companion(DEMO, onboard, "rover1", "--no-feed", "--component-id", 192, "--confidence-rate", 4)
    procs.sitl(DEMO, onboard, gcs_port, "--speedup", 1)  # real time, one step a second: few assessments
    wait_for(lambda: gcs.of("NAMED_VALUE_FLOAT", compid=192), 60, "the first confidence")
    t = time.monotonic()
    time.sleep(3.0)
    conf = [m for m in gcs.of("NAMED_VALUE_FLOAT", t, compid=192) if m.name == "conf"]
    assert len(conf) >= 9, len(conf)  # 4 Hz for 3 s, whatever the assessments did
    assert len({m.time_boot_ms for m in conf}) == len(conf)
    assert not gcs.of("NAMED_VALUE_FLOAT", compid=191) and gcs.texts(192)  # it speaks as 192 only
    out = comp.output()
    assert "asked for GLOBAL_POSITION_INT every 250 ms, MISSION_CURRENT every 1000 ms" in out
    assert "no GLOBAL_POSITION_INT" not in out


def test_a_stream_that_does_not_arrive_is_named(procs):
    port = free_port()
    comp = procs.companion(DEMO, port, "rover1", "--no-feed", "--authority", "advise")
    vehicle = SilentOnUpload(port)  # heartbeats and frames only: no position, no mission state, no answers
    try:
        # both lines: they are written one after the other, and the file can be read between them
        def both_named():
            out = comp.output()
            return out if all(f"no {m} from the vehicle" in out for m in ("GLOBAL_POSITION_INT", "MISSION_CURRENT")) \
                else None
        out = wait_for(both_named, 30, "the missing-stream lines")
        assert "asking with REQUEST_DATA_STREAM" in out and "SRn_POSITION" in out
    finally:
        vehicle.close()
