"""MAVProxy, headless, with commands piped on stdin once the link is up: waypoints, modes, arming, and the
companion's report lines (component 191), which MAVProxy shows with `--target-system 1 --target-component 0`."""
import queue
import re
import subprocess
import sys
import threading
import time

import pytest

from mission_specs.model.geo import GridFrame
from mission_specs import load_spec
from etgoa_msgs.ports import free_port
from tests.support import DEMO, ROOT
from tests.support.sitl import goal_e7

pytest.importorskip("MAVProxy")
pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)


class MavProxy:
    def __init__(self, port, cwd, *extra):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}", *extra],
            cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def expect(self, pattern, timeout=15.0) -> str:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"MAVProxy never printed {pattern!r}; output:\n" + "\n".join(self.seen[-40:]))
            self.seen.append(line)
            if rx.search(line):
                return line

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def stop(self):
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()  # end of input: MAVProxy exits
                self.proc.wait(5)
            except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
                self.proc.kill()
                self.proc.wait(5)


def test_mavproxy_loads_waypoints_changes_mode_arms_and_prints_statustext(sitl, tmp_path):
    port = free_port()
    frame = GridFrame.from_spec(SPEC)
    hlat, hlon = frame.cell_to_latlon(*SPEC.world.start)
    glat, glon = (v / 1e7 for v in goal_e7(SPEC, 0))
    (tmp_path / "wp.txt").write_text(
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{hlat:.7f}\t{hlon:.7f}\t{SPEC.world.origin_alt_m}\t1\n"
        f"1\t0\t3\t16\t0\t0\t0\t0\t{glat:.7f}\t{glon:.7f}\t0\t1\n")
    mp = MavProxy(port, tmp_path)
    try:
        s = sitl(DEMO, "--speedup", 20, gcs_port=port)
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"Mode HOLD")
        mp.send("wp load wp.txt")
        mp.expect(r"MISSION_ACK: TYPE_MISSION: ACCEPTED")
        mp.send("mode GUIDED")
        mp.expect(r"Mode GUIDED")
        s.companion.wait("HEARTBEAT", lambda m: m.custom_mode == 15)  # the vehicle agrees
        mp.send("arm throttle")
        mp.expect(r"AP: Armed")  # the vehicle's STATUSTEXT
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.send("mode AUTO")
        mp.expect(r"Mode AUTO|AUTO>")  # the prompt follows the mode in the heartbeat
        mp.expect(r"AP: Reached goal A1")
        mp.expect(r"AP: Mission complete")
        mp.expect(r"Mode HOLD")
        assert not any("fence breach" in line for line in mp.seen)
    finally:
        mp.stop()


def test_an_operator_sees_the_companions_reports_and_confidence_in_mavproxy(tmp_path):
    """The README's MAVProxy line shows `ETGOA A1 conf ...`; MAVProxy's default (the autopilot's texts only) does not."""
    gcs, plain, onboard = free_port(), free_port(), free_port()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    shown = MavProxy(gcs, tmp_path / "a", "--target-system", "1", "--target-component", "0")
    default = MavProxy(plain, tmp_path / "b")
    procs = []
    try:
        # a second ground station on the SITL's --out link, with MAVProxy's default settings
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "sitl_sim", str(DEMO), "--speedup", "10", "--gcs", f"udpout:127.0.0.1:{gcs}",
             "--out", f"udpout:127.0.0.1:{plain}", "--companion", f"udpout:127.0.0.1:{onboard}", "--quiet"],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "etgoa.cli", "companion", str(DEMO), "--connect", f"udpin:127.0.0.1:{onboard}",
             "--no-feed", "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        shown.expect(r"Detected vehicle 1:1", 30)
        shown.expect(r"AP: ETGOA A\d conf \d\.\d\d", 30)  # the companion's first assessment
        for _ in range(10):  # (the command may run before MAVProxy has handled the values sent after the text)
            shown.send("status NAMED_VALUE_FLOAT")
            try:
                shown.expect(r"NAMED_VALUE_FLOAT \{.*name : conf", 2)  # graphable: graph NAMED_VALUE_FLOAT[conf].value
                break
            except AssertionError:
                continue
        else:
            raise AssertionError("MAVProxy never showed NAMED_VALUE_FLOAT conf:\n" + "\n".join(shown.seen[-40:]))
        if not any(re.search(r"AP: ETGOA delivered at A\d", line) for line in shown.seen):
            shown.expect(r"AP: ETGOA delivered at A\d", 60)
        default.expect(r"AP: Mission complete", 30)
        default.proc.stdin.close()  # let it flush what it printed and exit
        default.proc.wait(10)
        time.sleep(0.5)  # the reader thread drains the rest of its output
        while not default.lines.empty():
            default.seen.append(default.lines.get())
        assert not any("ETGOA" in line for line in default.seen)  # why the README names the setting
        assert any("AP: Armed" in line for line in default.seen)
    finally:
        for p in procs:
            p.terminate()
            p.wait(10)
        shown.stop()
        default.stop()
