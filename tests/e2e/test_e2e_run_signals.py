"""`etgoa run` stopped by a signal, as systemd, a closed terminal or `kill` would: every child
(SITL, companion, gcs view) is gone within seconds, checked by pid, and the record says it is partial.

The run is started in its own session so the signal reaches the parent alone, as `kill PID`
does: a terminal's Ctrl-C reaches the whole group, which hid the orphans.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from etgoa.processes import children, running
from tests.support import PYTHON, ROOT
from tests.support.e2e import wait_for

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_stops_every_child_and_marks_the_record_partial(tmp_path, sig):
    out = tmp_path / "rec"
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    log = open(tmp_path / "run.out", "w")
    run = subprocess.Popen([PYTHON, "-m", "etgoa.cli", "run", "demo", "--seed", "8", "--speedup", "2",
                            "--out", str(out)], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                           stdin=subprocess.DEVNULL, start_new_session=True)
    kids = []
    try:
        kids = wait_for(lambda: k if len(k := children(run.pid)) == 3 else None, 60, "sitl, companion and gcs")
        # mid-run: the vehicle is driving and its tlog growing
        wait_for(lambda: (out / "sitl.tlog").exists() and (out / "sitl.tlog").stat().st_size > 20_000, 60,
                 "the SITL's tlog growing")
        t = time.monotonic()
        run.send_signal(sig)
        rc = run.wait(20)
        assert rc == 128 + sig, (tmp_path / "run.out").read_text()
        wait_for(lambda: not any(running(k) for k in kids), 5, "every child gone")
        assert time.monotonic() - t < 15
        meta = json.loads((out / "run.json").read_text())
        assert meta["partial"] is True and meta["stopped_by"] == sig.name
        text = (tmp_path / "run.out").read_text()
        assert f"stopped by {sig.name}" in text and "partial" in text
        size = (out / "sitl.tlog").stat().st_size
        time.sleep(1.0)
        assert (out / "sitl.tlog").stat().st_size == size  # nothing writes on
        replay = subprocess.run([PYTHON, "-m", "etgoa.cli", "replay", str(out)], cwd=ROOT, env=env,
                                capture_output=True, text=True, timeout=120)
        assert f"partial record: etgoa run was stopped by {sig.name}" in replay.stderr, replay.stderr
    finally:
        for pid in [run.pid, *kids]:
            if running(pid):
                os.kill(pid, signal.SIGKILL)
        run.wait(10)
        log.close()
