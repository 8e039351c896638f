"""The MCAP record of a real `etgoa run` (SITL + companion processes, lockstep, loopback):
read back with the `mcap` library, every message checked against its channel's JSON Schema,
nothing missing beside the companion's own log and the SITL's tlog; replay and plot read it
to the same results; a file cut mid-chunk, or whose writer was SIGKILLed, reads up to the
last whole chunk."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections import Counter

import pytest

os.environ.setdefault("MAVLINK20", "1")
pytest.importorskip("mcap")

from mcap.reader import make_reader  # noqa: E402

from etgoa.commands.replay import load_record  # noqa: E402
from etgoa.commands.tlog import TlogStats, read_tlog  # noqa: E402
from etgoa.records import mcap_format as fmt  # noqa: E402
from etgoa.records.mcap_reader import read_record  # noqa: E402
from etgoa_msgs.feed_types import json_schema  # noqa: E402
from tests.support.json_subset import errors, validator  # noqa: E402

ETGOA = [sys.executable, "-m", "etgoa.cli"]
ENV = dict(os.environ, MAVLINK20="1")


def etgoa(*args, timeout=180):
    return subprocess.run(ETGOA + [str(a) for a in args], capture_output=True, text=True, env=ENV, timeout=timeout)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    res = etgoa("run", "demo", "--seed", "6", "--out", out, "--no-view", "--speedup", "20")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "run.mcap with" in res.stdout
    return out


def test_every_channel_has_a_schema_and_every_message_validates(run):
    with open(run / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        checks, per_topic = {}, Counter()
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            if schema.id not in checks:
                checks[schema.id] = validator(json.loads(schema.data))
            checks[schema.id](json.loads(message.data))
            per_topic[channel.topic] += 1
    topics = {c.topic for c in summary.channels.values()}
    assert {f"/rover1/{c}" for c in ("assessment", "telemetry", "event", "mission", "belief")} <= topics
    assert {"/mavlink/companion/in", "/mavlink/companion/out", "/mavlink/gcs/out"} <= topics
    assert sum(summary.statistics.channel_message_counts.values()) == sum(per_topic.values())
    assert json.loads(reader_metadata(run)["seed"]) == 6
    # every event again as a foxglove.Log, for the Log panel (etgoa/records/event_log.py)
    log_schema = next(s for s in summary.schemas.values() if s.name == "foxglove.Log")
    assert per_topic["/rover1/log"] == per_topic["/rover1/event"] > 0 and log_schema.encoding == "jsonschema"


def test_the_run_has_a_foxglove_layout_for_its_own_topics_and_goals(run):
    layout = json.loads((run / "foxglove-layout.json").read_text())
    text = json.dumps(layout)
    mission = next(p for _, c, p in read_record(run / "run.mcap").feed() if c == "mission")
    for goal in (g["name"] for g in mission["goals"]):
        assert f'/rover1/assessment.goals[:]{{name==\\"{goal}\\"}}.confidence' in text
    for m in mission["si_threshold"]:
        assert f"/rover1/telemetry.si.{m}" in text
    assert '"panelType": "Log"' in text and '"topicToRender": "/rover1/log"' in text


def reader_metadata(run) -> dict:
    with open(run / "run.mcap", "rb") as f:
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == "run"]
    return meta.metadata


def test_nothing_recorded_is_missing(run):
    contents = read_record(run / "run.mcap")
    assert contents.complete and contents.error is None
    by_channel: dict[str, list[int]] = {}
    for vehicle, channel, payload in contents.feed():
        assert vehicle == "rover1"
        by_channel.setdefault(channel, []).append(payload["seq"])
    for channel, seqs in by_channel.items():  # the feed's own numbering: no gap, no repeat
        assert sorted(seqs) == list(range(1, len(seqs) + 1)), channel
    logged = [json.loads(line) for line in (run / "assessments.jsonl").read_text().splitlines() if line.strip()]
    assessments = [p for _, c, p in contents.feed() if c == "assessment"]
    assert [(a["step"], a["trigger"], a["chosen"]) for a in assessments] == \
        [(r["step"], r["trigger"], r["chosen"]) for r in logged]
    assert len(by_channel["mission"]) == 1 and by_channel["telemetry"]
    stats = TlogStats()
    tlog = list(read_tlog(run / "sitl.tlog", stats))
    frames = contents.frames()
    assert len(frames) == stats.records  # every frame the SITL logged, each once
    assert [t for t, _ in frames] == [r.t_us for r in tlog]
    assert Counter(b["type"] for _, b in frames if b["type"]) == Counter(r.msg.get_type() for r in tlog)
    assert {(b["link"], b["direction"]) for _, b in frames} >= {("companion", "in"), ("companion", "out")}
    assert all(b["direction"] == "in" for _, b in frames if b["type"] == "ETGOA_STEP_ACK")


def test_replay_and_plot_read_the_mcap_to_the_same_results(run):
    results = {}
    for source in ("mcap", "files"):
        res = etgoa("replay", run, "--source", source, "--json")
        assert res.returncode == 0, res.stderr
        results[source] = json.loads(res.stdout)
        assert results[source]["differences"] == []
    assert "run.mcap" in results["mcap"]["recorded_from"]
    assert results["mcap"]["recorded"] == results["files"]["recorded"]
    assert results["mcap"]["replayed"] == results["files"]["replayed"]
    a, b = load_record(run, source="mcap"), load_record(run, source="files")  # what plot draws
    assert [(s.step, s.x, s.y, s.flags) for s, _ in a.frames] == [(s.step, s.x, s.y, s.flags) for s, _ in b.frames]
    assert [h for _, hs in a.frames for h in hs] == [h for _, hs in b.frames for h in hs]
    assert [(r["step"], r["chosen"], [g["confidence"] for g in r["goals"]]) for r in a.log_records] == \
        [(r["step"], r["chosen"], [g["confidence"] for g in r["goals"]]) for r in b.log_records]
    res = etgoa("plot", run / "run.mcap", "--out", run / "plots")
    assert res.returncode == 0, res.stderr
    assert (run / "plots" / "timeline.png").stat().st_size > 0 and (run / "plots" / "map.svg").exists()


def test_a_file_cut_mid_chunk_reads_up_to_the_last_whole_chunk(run, tmp_path):
    data = (run / "run.mcap").read_bytes()
    full = read_record(run / "run.mcap").messages
    with open(run / "run.mcap", "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 3
    cut_chunk = chunks[len(chunks) // 2]
    whole_end = cut_chunk.chunk_start_offset  # the chunks before it and their message indexes
    (tmp_path / "cut.mcap").write_bytes(data[:cut_chunk.chunk_start_offset + cut_chunk.chunk_length // 2])
    (tmp_path / "whole.mcap").write_bytes(data[:whole_end])
    cut, whole = read_record(tmp_path / "cut.mcap"), read_record(tmp_path / "whole.mcap")
    assert not cut.complete and cut.error
    assert len(cut.messages) == len(whole.messages) > 0
    assert [m.data for m in cut.messages] == [m.data for m in full[:len(cut.messages)]]
    assert load_record(tmp_path / "cut.mcap").frames  # still replayable, as far as it goes


WRITER = r"""
import sys, time
from etgoa.records.mcap_writer import McapRecordWriter
w = McapRecordWriter(sys.argv[1], {"spec": "demo"}, flush_s=1e9)
for seq in range(1, 10**7):
    w.feed("rover1", "telemetry", {"schema": 1, "vehicle": "rover1", "time": time.time(), "seq": seq,
                                   "step": seq, "x": 1.0, "y": 2.0, "si": {"craters": 0.5}}, time.time())
    if seq % 50 == 0:
        w.maybe_flush(force=True)
        print(seq, flush=True)
"""


def test_a_writer_killed_mid_write_leaves_every_flushed_chunk(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        flushed = 0
        while flushed < 400:
            flushed = int(proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    contents = read_record(path)
    assert not contents.complete
    seqs = [p["seq"] for _, _, p in contents.feed()]
    assert len(seqs) >= flushed and seqs == list(range(1, len(seqs) + 1))
    assert contents.metadata["run"] == {"spec": "demo"}
    check = validator(json_schema("telemetry"))
    for _, _, payload in contents.feed():
        check(payload)


def test_the_schemas_are_the_feed_types_and_refuse_what_the_feed_never_sends():
    event = json_schema("event")
    assert event["required"] == ["schema", "vehicle", "time", "kind", "detail"]
    good = {"schema": 1, "vehicle": "r", "time": 1.0, "seq": 2, "step": None, "kind": "link_lost", "detail": {}}
    assert errors(event, good) == [] and errors(event, {**good, "extra": [1]}) == []
    assert errors(event, {k: v for k, v in good.items() if k != "kind"})
    assert errors(json_schema("assessment"), {**good, "goals": [{"name": "A1", "confidence": "high"}]})
    assert errors(fmt.FRAME_SCHEMA, {"link": "gcs", "link_id": 0, "direction": "sideways", "frame": ""})


def test_the_shipped_foxglove_layout_is_the_generated_one_on_the_record_topics():
    pytest.importorskip("foxglove")
    from etgoa.records.foxglove_layout import layout
    from tests.support import ROOT

    shipped = (ROOT / "docs" / "foxglove-layout.json").read_text().strip()
    assert shipped == layout()
    for topic in ("/rover1/telemetry", "/rover1/assessment", "/rover1/belief", "/rover1/event", "/rover1/log"):
        assert topic in shipped


def test_a_layout_for_a_record_of_several_vehicles_has_a_tab_each(tmp_path):
    pytest.importorskip("foxglove")
    from etgoa.records.foxglove_layout import main, record_vehicles
    from etgoa.records.mcap_writer import McapRecordWriter

    writer = McapRecordWriter(tmp_path / "two.mcap")
    envelope = {"schema": 1, "time": 1.0}
    writer.feed("r1", "mission", {**envelope, "vehicle": "r1", "goals": [{"name": "G1"}, {"name": "G2"}],
                                  "si_threshold": {"rocks": 0.1}}, 1.0)
    writer.feed("r2", "assessment", {**envelope, "vehicle": "r2", "goals": [{"name": "H1"}]}, 1.0)
    writer.feed("r2", "telemetry", {**envelope, "vehicle": "r2", "si": {"dust": 0.5}}, 1.0)
    writer.feed("r2", "event", {**envelope, "vehicle": "r2", "kind": "broken", "step": 7, "detail": {"hits": 5}}, 1.0)
    writer.close()
    contents = read_record(tmp_path / "two.mcap")
    assert record_vehicles(contents.feed()) == {"r1": (["G1", "G2"], ["rocks"]), "r2": (["H1"], ["dust"])}
    (log,) = [m.json() for m in contents.messages if m.topic == "/r2/log"]
    assert log == {"timestamp": {"sec": 1, "nsec": 0}, "level": 4, "message": "step 7 broken hits=5", "name": "r2",
                   "file": "", "line": 0}
    assert main(["--record", str(tmp_path / "two.mcap"), str(tmp_path / "layout.json")]) == 0
    layout = json.loads((tmp_path / "layout.json").read_text())
    assert layout["content"]["type"] == "tabs" and [t["title"] for t in layout["content"]["tabs"]] == ["r1", "r2"]
    text = json.dumps(layout)
    assert "/r1/log" in text and "/r2/log" in text and "G2" in text and "/r2/telemetry.si.dust" in text
    assert main(["--record", str(tmp_path / "layout.json")]) == 2  # not a record: one line, exit 2
