"""`etgoa tlog`, `etgoa replay` and `etgoa plot` on a real recorded run (SITL + companion processes).

One `etgoa run demo --seed 6 --out DIR` (lockstep, real processes on loopback) is recorded per module;
the replay of it with unchanged settings must find zero differing decisions, and with another
delta it must find some. The tlog reader is also checked on a hand-made tlog, byte for byte.
"""
from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys

import pytest

os.environ.setdefault("MAVLINK20", "1")

from etgoa.commands.tlog import TlogError, TlogStats, read_tlog  # noqa: E402
from etgoa_msgs.mavlink import etgoa as mav  # noqa: E402

ETGOA = [sys.executable, "-m", "etgoa.cli"]
ENV = dict(os.environ, MAVLINK20="1")


def etgoa(*args, timeout=180):
    return subprocess.run(ETGOA + [str(a) for a in args], capture_output=True, text=True, env=ENV, timeout=timeout)


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    # seed 6: a run that re-assesses on the way (seed 0 delivers on its first assessment alone)
    res = etgoa("run", "demo", "--seed", "6", "--out", out, "--no-view", "--speedup", "20")
    assert res.returncode == 0, res.stderr[-2000:]
    assert (out / "sitl.tlog").stat().st_size > 0 and (out / "assessments.jsonl").exists()
    return out, res.stdout


def _frame(msg, seq=0) -> bytes:
    link = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    link.seq = seq
    return bytes(msg.pack(link))


def test_read_tlog_decodes_our_dialect_and_refuses_a_truncated_file(tmp_path):
    sensor = mav.MAVLink_etgoa_sensor_message(40, 3, 11.0, 12.0, 2, 1, 0, 0, 0, 1)
    text = mav.MAVLink_statustext_message(6, b"ETGOA A1 conf 0.90 likely", 0, 0)
    data = struct.pack(">Q", 1_000_000) + _frame(sensor) + struct.pack(">Q", 1_500_000) + _frame(text, 1)
    good = tmp_path / "good.tlog"
    good.write_bytes(data)
    recs = list(read_tlog(good))
    assert [r.msg.get_type() for r in recs] == ["ETGOA_SENSOR", "STATUSTEXT"]
    assert recs[0].t_us == 1_000_000 and recs[0].msg.step == 3 and recs[0].msg.x == 11.0
    bad = tmp_path / "cut.tlog"
    bad.write_bytes(data[:-5])  # the recorder stopped mid-frame: the frames before it are used
    stats = TlogStats()
    assert [r.msg.get_type() for r in read_tlog(bad, stats)] == ["ETGOA_SENSOR"]
    assert "cut.tlog: last frame cut short" in stats.cut
    res = etgoa("tlog", bad)
    assert res.returncode == 0 and res.stderr.count("\n") == 1 and "cut.tlog" in res.stderr
    (tmp_path / "junk.tlog").write_bytes(data[:8] + b"no frame here")
    with pytest.raises(TlogError, match="junk.tlog: no MAVLink frame"):
        list(read_tlog(tmp_path / "junk.tlog"))


def test_tlog_command_lines_types_and_json(record, tmp_path):
    out, _ = record
    res = etgoa("tlog", out / "sitl.tlog", "--types", "etgoa_sensor,STATUSTEXT")
    assert res.returncode == 0, res.stderr
    names = {line.split()[4] for line in res.stdout.splitlines()}
    assert names == {"ETGOA_SENSOR", "STATUSTEXT"}
    assert "UNKNOWN" not in res.stdout
    assert " in  companion        1/191 STATUSTEXT" in res.stdout  # the companion's reports, as the vehicle got them
    js = [json.loads(line) for line in etgoa("tlog", out / "sitl.tlog", "--json", "--types", "ETGOA_SENSOR")
          .stdout.splitlines()]
    assert js and all(j["type"] == "ETGOA_SENSOR" and j["comp"] == 1 for j in js)
    assert js[0]["fields"]["step"] == 0 and js[0]["fields"]["x"] == 10.0
    # the vehicle sends each frame on both links: the tlog holds it twice, the listing once, naming both
    assert all(j["direction"] == "out" and j["links"] == ["gcs", "companion"] for j in js)
    raw = [r for r in read_tlog(out / "sitl.tlog") if r.msg.get_type() == "ETGOA_SENSOR"]
    assert len(raw) == 2 * len(js)
    # without the .links file: every record as recorded, in the old columns
    plain = tmp_path / "plain.tlog"
    plain.write_bytes((out / "sitl.tlog").read_bytes())
    lines = etgoa("tlog", plain, "--types", "ETGOA_SENSOR").stdout.splitlines()
    assert len(lines) == len(raw) and all(line.split()[2] == "ETGOA_SENSOR" for line in lines)


def test_run_says_where_the_rover_ended(record):
    out, stdout = record
    line = next(ln for ln in stdout.splitlines() if "outcome:" in ln)
    assert re.search(r"outcome: delivered at A\d \(\d+,\d+\) at step \d+, \d+ crater hits?;", line), line
    assert json.loads((out / "run.json").read_text())["seed"] == 6


def test_replay_with_unchanged_settings_reproduces_every_decision(record):
    out, _ = record
    res = etgoa("replay", out, "--json", "--source", "files")  # a run folder's run.mcap is tested in test_mcap_record
    assert res.returncode == 0, res.stderr
    r = json.loads(res.stdout)
    assert r["recorded_from"].endswith("assessments.jsonl") and len(r["recorded"]) >= 2
    assert r["differences"] == [] and [d["step"] for d in r["replayed"]] == [d["step"] for d in r["recorded"]]
    text = etgoa("replay", out).stdout
    assert "0 differing decisions" in text


def test_replay_from_the_tlog_alone_reads_the_companions_statustext(record, tmp_path):
    out, _ = record
    res = etgoa("replay", out / "sitl.tlog", "--spec", "demo", "--seed", "6", "--json")  # a tlog does not say the seed
    r = json.loads(res.stdout)
    assert "STATUSTEXT" in r["recorded_from"] and r["differences"] == []
    assert r["recorded"] == [{"step": d["step"], "trigger": d["trigger"], "goal": d["goal"]}
                             for d in json.loads(etgoa("replay", out, "--json").stdout)["replayed"]]


def test_replay_with_another_trigger_reports_the_differences(record):
    # the paper's per-step threshold at delta 0.3 re-assesses on steps the recorded run let pass
    out, _ = record
    r = json.loads(etgoa("replay", out, "--json", "--trigger", "si", "--delta", "0.3").stdout)
    assert r["settings"]["delta"] == {"craters": 0.3, "dust": 0.3} and r["settings"]["trigger"] == "si"
    assert r["differences"], r["replayed"]
    text = etgoa("replay", out, "--trigger", "si", "--delta", "0.3").stdout
    assert f"{len(r['differences'])} differing decision" in text and "recorded" in text.splitlines()[2]


def test_replay_and_plot_refuse_bad_records_in_one_line(tmp_path):
    for cmd in ("replay", "plot"):
        extra = ["--out", tmp_path / "o"] if cmd == "plot" else []
        res = etgoa(cmd, tmp_path / "nothing", *extra)
        assert res.returncode == 2 and res.stderr.count("\n") == 1 and "nothing" in res.stderr, res.stderr
    (tmp_path / "junk.tlog").write_bytes(b"not a tlog at all")
    res = etgoa("replay", tmp_path / "junk.tlog", "--spec", "demo")
    assert res.returncode == 2 and "junk.tlog" in res.stderr and "Traceback" not in res.stderr


def test_plot_writes_png_and_svg_of_timeline_and_map(record, tmp_path):
    out, _ = record
    res = etgoa("plot", out, "--out", tmp_path / "plots")
    assert res.returncode == 0, res.stderr
    for name in ("timeline", "map"):
        assert (tmp_path / "plots" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        svg = (tmp_path / "plots" / f"{name}.svg").read_text()
        assert svg.lstrip().startswith("<?xml") and "<svg" in svg
