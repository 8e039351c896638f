"""`etgoa fleet`: three rovers (SITL + companion each, system ids 1..3) behind one zenoh router,
with `etgoa dashboard` and `etgoa gcs` watching, as real processes on loopback.

Each rover's episode must end as the same seed does alone (in-process `run_episode`, assessment
for assessment), both watchers must have seen all three with no feed message missed (counted
from the feed's seq), and SIGTERM mid-run must leave no process behind, checked by pid.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from etgoa.fleet_rovers import seed_of, solo_outcome
from mission_specs import load_spec
from mission_specs.model.policies import spec_policies
from tests.support import DEMO, PYTHON, ROOT
from tests.support.e2e import children, cmdline, running, wait_for

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)
ROVERS, SEED = 3, 20


def _fleet(tmp_path, *args, log_name="fleet.out"):
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    env.pop("ZENOH_CONFIG", None)
    log = open(tmp_path / log_name, "w")
    proc = subprocess.Popen([PYTHON, "-m", "etgoa.cli", "fleet", str(DEMO), "--rovers", str(ROVERS), "--http",
                             "127.0.0.1:0", "--no-view", "--out", str(tmp_path / "rec"), *map(str, args)],
                            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    return proc, log


def test_three_rovers_end_as_alone_and_both_watchers_miss_nothing(tmp_path):
    proc, log = _fleet(tmp_path, "--seed", SEED, "--speedup", 10)
    try:
        rc = proc.wait(400)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
        log.close()
    text = (tmp_path / "fleet.out").read_text()
    assert rc == 0, text
    rec = tmp_path / "rec"
    done = {r["vehicle"]: r for r in map(json.loads, (rec / "fleet.jsonl").read_text().splitlines())}
    assert sorted(done) == ["rover1", "rover2", "rover3"]
    policies = spec_policies(SPEC)
    for k in range(1, ROVERS + 1):
        vid, seed = f"rover{k}", seed_of(SEED, k, 0, ROVERS)
        assert (done[vid]["sysid"], done[vid]["seed"]) == (k, seed)
        assert done[vid]["result"] == solo_outcome(SPEC, policies, seed), (vid, done[vid])
        ref = run_episode(SPEC, policies, "etgoa", seed)
        logged = [json.loads(line) for line in (rec / vid / "episode1" / "assessments.jsonl").read_text().splitlines()]
        assert [(a["step"], a["trigger"], a["chosen"]) for a in logged] == \
            [(a.step, a.trigger, SPEC.goals[a.chosen].name) for a in ref.assessments], vid
    every = "3 vehicles; feed messages missed (seq gaps): rover1 0, rover2 0, rover3 0"
    assert f"etgoa gcs: {every}" in (rec / "gcs.log").read_text()
    assert f"etgoa dashboard: {every}" in (rec / "dashboard.log").read_text()
    assert f"[etgoa fleet] etgoa gcs: {every}" in text and "3 episodes" in text
    # the gcs's record holds the three feeds, each under its own id
    vehicles = {json.loads(line)["vehicle"] for line in (rec / "feed.jsonl").read_text().splitlines()}
    assert vehicles == {"rover1", "rover2", "rover3"}


def test_sigterm_stops_every_rover_and_watcher_and_marks_the_record_partial(tmp_path):
    proc, log = _fleet(tmp_path, "--episodes", 0, "--speedup", 2)
    kids = []
    try:
        # 3 companions, 3 SITLs, the gcs and the dashboard
        kids = wait_for(lambda: k if len(k := children(proc.pid)) == 2 * ROVERS + 2 else None, 90, "every child")
        roles = sorted(cmdline(pid)[3] for pid in kids)
        assert roles == ["companion"] * 3 + ["dashboard", "gcs"] + ["sitl"] * 3, roles
        wait_for(lambda: all((tmp_path / "rec" / f"rover{k}" / "episode1" / "assessments.jsonl").exists()
                             for k in range(1, ROVERS + 1)), 90, "every rover assessing")
        t = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(30)
        assert rc == 128 + signal.SIGTERM, (tmp_path / "fleet.out").read_text()
        wait_for(lambda: not any(running(k) for k in kids), 5, "every child gone")
        assert time.monotonic() - t < 20
        meta = json.loads((tmp_path / "rec" / "fleet.json").read_text())
        assert meta["partial"] is True and meta["stopped_by"] == "SIGTERM" and meta["rovers"] == ROVERS
        assert "stopped by SIGTERM" in (tmp_path / "fleet.out").read_text()
    finally:
        for pid in [proc.pid, *kids]:
            if running(pid):
                os.kill(pid, signal.SIGKILL)
        proc.wait(10)
        log.close()
