"""A flood of 60 KiB payloads: the ground station's queue stays bounded (counted drops) and
`etgoa gcs --record` rotates instead of growing without end.

Issue 18 measured `gcs --record` under such a flood at 1.8 GB RSS in 10 s and a record growing
45 MB/s with no cap. ETGOA_CAMPAIGN=1 floods 20,000 payloads instead of 1,500.
"""
from __future__ import annotations

import json
import os
import time

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import make_config
from etgoa.gcs_output import Output, Record
from etgoa.ground_station import GroundStation
from etgoa.feed_view import Message
from tests.support.feed import Gcs, free_tcp_endpoint, wait_until

FLOOD = 20_000 if os.environ.get("ETGOA_CAMPAIGN") == "1" else 1_500
PAD = "x" * (60 * 1024)


def payload(i):
    return fs.encode({"schema": 1, "vehicle": "r1", "time": 1e9 + i, "seq": i + 1, "step": i, "pad": PAD})


def test_the_station_queue_is_bounded_and_counts_what_it_drops(sessions):
    session = sessions(make_config("peer"))
    warnings = []
    with GroundStation(session, "etgoa", "*", warn=warnings.append) as station:
        for i in range(FLOOD):  # nobody calls get() meanwhile: the consumer is stalled
            session.put("etgoa/r1/telemetry", payload(i))
        assert wait_until(lambda: station._queue.qsize() + station.dropped >= FLOOD, timeout=30)
        queued, held = station._queue.qsize(), station._queued_bytes
        print(f"\ncampaign: gcs queue: {FLOOD} payloads of 60 KiB to a stalled consumer: {queued} queued "
              f"({held / 2**20:.1f} MiB), {station.dropped} dropped and counted")
        assert held <= GroundStation.MAX_QUEUED_BYTES and queued <= GroundStation.MAX_QUEUED
        assert station.dropped == FLOOD - queued > 0
        assert sum("dropping" in w for w in warnings) == 1
        drained = 0
        while station.get(0.05) is not None:
            drained += 1
        assert drained == queued and station._queued_bytes == 0
        session.put("etgoa/r1/telemetry", payload(FLOOD))  # room again once it is read
        assert station.get(5.0).payload["seq"] == FLOOD + 1


def test_the_record_rotates_past_its_cap(tmp_path):
    path = tmp_path / "feed.jsonl"
    cap = 256 * 1024
    record = Record(str(path), max_bytes=cap, keep=2)
    line = json.dumps({"pad": PAD})
    for _ in range(100):
        record.write(line)
    record.close()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["feed.jsonl", "feed.jsonl.1", "feed.jsonl.2"] and record.rotations > 2
    assert all((tmp_path / f).stat().st_size <= cap for f in files)
    assert all(json.loads(text) for f in files for text in (tmp_path / f).read_text().splitlines())
    # an existing record counts towards the cap: a restart does not start a fresh allowance
    again = Record(str(path), max_bytes=cap, keep=0)
    for _ in range(10):
        again.write(line)
    again.close()
    assert path.stat().st_size <= cap


def test_gcs_record_under_a_flood_stays_within_its_cap(tmp_path, sessions):
    ep = free_tcp_endpoint()
    record = tmp_path / "feed.jsonl"
    gcs = Gcs("--zenoh-listen", ep, "--zenoh-mode", "router", "--record", str(record),
              "--record-max-mb", "1", "--duration", "60")
    flooder = sessions(make_config("peer", connect=[ep]))
    try:
        assert wait_until(lambda: flooder.put("etgoa/r1/telemetry", payload(0)) or record.exists()
                          and record.stat().st_size > 0, timeout=30)
        t0 = time.monotonic()
        for i in range(FLOOD):
            flooder.put("etgoa/r1/telemetry", payload(i))
        wait_until(lambda: (tmp_path / "feed.jsonl.2").exists(), timeout=20)
        sizes = {p.name: p.stat().st_size for p in tmp_path.iterdir()}
        print(f"\ncampaign: gcs --record-max-mb 1: {FLOOD} payloads of 60 KiB in {time.monotonic() - t0:.1f} s, "
              f"record files {sorted(sizes)}, {sum(sizes.values()) / 2**20:.1f} MiB on disk")
        assert set(sizes) <= {"feed.jsonl", "feed.jsonl.1", "feed.jsonl.2"}
        assert all(size <= 2**20 for size in sizes.values())
    finally:
        assert gcs.stop() == 0


def test_output_passes_its_record_cap_on():
    class Stream:
        def isatty(self):
            return False

    out = Output(Stream(), as_json=False, record=os.devnull, refresh=None, record_max_bytes=10, record_keep=1)
    assert (out.record.max_bytes, out.record.keep) == (10, 1)
    out.close()
    assert Message("k", "v", "alive", alive=True).to_json()["alive"] is True
