"""Episodes over any link: a SITL process and the in-process companion joined by the URLs a test names.

`run_linked_episode` is `etgoa.experiments.mavlink_episode.run_episode_mavlink` with the
transport left open: the SITL gets `--companion SITL_URL` and the companion connects with
COMPANION_URL, so UDP, TCP (either side the server) and serial links play the same
lockstep episode. `pty_pair` gives two pseudo-terminals joined by socat, as a USB cable
joins a flight controller and its companion.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time

import pytest

from companion.live import Companion, CompanionSettings
from companion.vehicle_link import VehicleLink
from etgoa.processes import stop
from tests.support import ROOT


def sitl_process(spec_path, *args, stdout=subprocess.DEVNULL, stderr=None) -> subprocess.Popen:
    env = dict(os.environ, MAVLINK20="1")
    return subprocess.Popen([sys.executable, "-m", "sitl_sim", str(spec_path), *map(str, args)], cwd=ROOT, env=env,
                            stdout=stdout, stderr=stderr)


def run_linked_episode(spec, policies, strategy: str, seed: int, companion_url: str, sitl_args: list,
                       timeout_s: float = 90.0, companion_first: bool = True, between=None) -> dict:
    """One lockstep episode; the companion's summary. `companion_first`: open its link before the SITL starts
    (it must, when it is the server); otherwise the SITL starts first and the companion connects to it.
    `between()` runs once the first side is up, before the other starts (e.g. a client squatting its port)."""
    err = tempfile.TemporaryFile()  # noqa: SIM115 - closed in the finally below, after the SITL stopped
    proc = None
    link = None
    try:
        if not companion_first:
            proc = sitl_process(spec.path, *sitl_args, "--seed", seed, "--speedup", 0, "--lockstep", stderr=err)
            time.sleep(1.0)  # its listening socket is up well before its first step
            if between:
                between()
        link = VehicleLink(companion_url)
        agent = Companion(CompanionSettings.of(spec, "sysid1", seed=seed, strategy=strategy,
                                               policies=policies), link)
        if proc is None:
            if between:
                between()
            proc = sitl_process(spec.path, *sitl_args, "--seed", seed, "--speedup", 0, "--lockstep", stderr=err)
        deadline = time.monotonic() + timeout_s
        try:
            agent.run(timeout_s=min(timeout_s, 30.0), linger_s=0.2,
                      stop=lambda: proc.poll() is not None or time.monotonic() > deadline)
            if agent.outcome is None:
                err.seek(0)
                raise AssertionError(f"episode did not end (SITL rc {proc.poll()}): {err.read()[-800:]!r}")
            return agent.summary()
        finally:
            agent.close()
    finally:
        stop(proc)
        if link is not None:
            link.close()
        err.close()


class PtyPair:
    """Two pseudo-terminals joined by socat: what is written to one is read from the other."""

    def __init__(self, tmp):
        socat = shutil.which("socat")
        if socat is None:  # .ci/run installs it; on a developer's machine the serial test is skipped
            if os.environ.get("CI"):
                raise RuntimeError("socat is not installed (Debian package socat)")
            pytest.skip("socat is not installed (Debian package socat): no serial-link test")
        self.a, self.b = str(tmp / "ttyA"), str(tmp / "ttyB")
        self.proc = subprocess.Popen([socat, "-d", "-d", f"pty,raw,echo=0,link={self.a}",
                                      f"pty,raw,echo=0,link={self.b}"], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        end = time.monotonic() + 5
        while not (os.path.exists(self.a) and os.path.exists(self.b)):
            if time.monotonic() > end or self.proc.poll() is not None:
                self.close()
                raise RuntimeError("socat made no pty pair")
            time.sleep(0.02)

    def close(self) -> None:
        stop(self.proc)
