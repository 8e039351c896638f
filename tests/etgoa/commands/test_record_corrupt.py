"""Every corrupt record is one clear error naming the file (and line), exit 2, in bounded time and
memory; a cut last line or frame is skipped with a warning and the rest used. Records are built
here, frame by frame, so no run is needed. Before: invalid UTF-8, 200,000 nested `[`, a step of
1e999, a seed of 1e999 and a spec given as a list were tracebacks (exit 1) from replay and plot;
a FIFO hung both; a 1 GB sparse file was read whole (2.1 GB RSS); a cut last line or tlog frame
refused the whole record."""
import json
import os
import struct
import subprocess
import sys
import time

import pytest

from etgoa.commands.replay import load_record
from etgoa.records.record_files import RecordFileError
from etgoa_msgs.mavlink import etgoa as mav

STEPS = 50


def _frame(msg, seq) -> bytes:
    link = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    link.seq = seq % 256
    return struct.pack(">Q", 1_000_000 + seq) + bytes(msg.pack(link))


def _tlog() -> bytes:
    return b"".join(_frame(mav.MAVLink_etgoa_sensor_message(100 * s, s, 10.0, 10.0, 0, 0, 0, 0, 0, 0), s)
                    for s in range(STEPS))


def _run(tmp_path, log=b"", meta=None, tlog=None):
    d = tmp_path / "rec"
    d.mkdir(exist_ok=True)
    (d / "run.json").write_bytes(json.dumps(meta or {"spec": "demo", "seed": 8}).encode() if not isinstance(meta, bytes)
                                 else meta)
    (d / "sitl.tlog").write_bytes(_tlog() if tlog is None else tlog)
    (d / "assessments.jsonl").write_bytes(log)
    return d


GOOD = json.dumps({"step": 20, "trigger": "start", "chosen": "A1"}).encode() + b"\n"
CORRUPT = {
    "invalid UTF-8": dict(log=GOOD + b'{"step": 21, "trigger": "\xff\xfe", "chosen": "A1"}\n' + GOOD),
    "nested": dict(log=GOOD + b"[" * 200_000 + b"\n" + GOOD),
    "step 1e999": dict(log=GOOD + b'{"step": 1e999, "trigger": "si", "chosen": "A1"}\n' + GOOD),
    "seed 1e999": dict(meta=b'{"spec": "demo", "seed": 1e999}'),
    "spec list": dict(meta={"spec": ["demo"], "seed": 1}),
    "seed NaN": dict(meta=b'{"spec": "demo", "seed": NaN}'),
}


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_a_corrupt_record_is_one_error_naming_the_file(tmp_path, case):
    d = _run(tmp_path, **CORRUPT[case])
    with pytest.raises(RecordFileError) as e:
        load_record(d)
    assert str(d) in str(e.value) and ("line 2" in str(e.value) or "run.json" in str(e.value)), e.value


def test_replay_and_plot_exit_2_with_one_line_not_a_traceback(tmp_path):
    d = _run(tmp_path, **CORRUPT["nested"])
    for cmd in ("replay", "plot"):
        extra = ["--out", str(tmp_path / "o")] if cmd == "plot" else []
        res = subprocess.run([sys.executable, "-m", "etgoa.cli", cmd, str(d), "--source", "files", *extra],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and res.stderr.count("\n") == 1 and "assessments.jsonl: line 2" in res.stderr, \
            res.stderr[-2000:]


def test_a_fifo_and_a_huge_sparse_file_are_refused_at_once(tmp_path):
    d = _run(tmp_path, log=GOOD)
    (d / "assessments.jsonl").unlink()
    os.mkfifo(d / "assessments.jsonl")  # nobody ever writes: open() alone would block
    t0 = time.monotonic()
    with pytest.raises(RecordFileError, match="not a regular file"):
        load_record(d)
    (d / "assessments.jsonl").unlink()
    with open(d / "sitl.tlog", "wb") as f:
        f.truncate(1 << 30)  # 1 GB, sparse: costs no disk
    with pytest.raises(RecordFileError, match="sitl.tlog: 1073741824 bytes, more than"):
        load_record(d)
    took = time.monotonic() - t0
    print(f"\ncampaign: records: FIFO and 1 GB sparse tlog refused in {took * 1000:.0f} ms")
    assert took < 2.0


def test_a_cut_last_line_and_a_cut_last_frame_are_skipped_and_the_rest_used(tmp_path):
    tlog = _tlog()
    d = _run(tmp_path, log=GOOD + b'{"step": 30, "trig', tlog=tlog[:-7])
    rec = load_record(d)
    assert len(rec.frames) == STEPS - 1 and len(rec.log_records) == 1
    assert len(rec.warnings) == 2 and any("line 2: cut short" in w for w in rec.warnings)
    assert any("last frame cut short" in w for w in rec.warnings)


def test_a_corrupt_run_mcap_is_one_error_naming_the_file(tmp_path):
    pytest.importorskip("mcap")

    bad = tmp_path / "run.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"[" * 200_000)
    with pytest.raises(RecordFileError) as e:
        load_record(bad)
    assert "run.mcap" in str(e.value)
    os.unlink(bad)
    os.mkfifo(bad)
    with pytest.raises(RecordFileError, match="run.mcap: not a regular file"):
        load_record(bad, spec="demo")


def test_a_second_run_into_a_used_out_is_refused(tmp_path):
    d = _run(tmp_path, log=GOOD)
    res = subprocess.run([sys.executable, "-m", "etgoa.cli", "run", "demo", "--out", str(d), "--no-view"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "already holds a record" in res.stderr, res.stderr[-2000:]
    assert (d / "assessments.jsonl").read_bytes() == GOOD  # nothing appended
