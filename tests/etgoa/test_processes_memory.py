"""etgoa.processes.memory_kib: the resident memory the benchmarks report, read from /proc."""
import os
import subprocess
import sys

from etgoa.processes import memory_kib


def test_resident_memory_follows_what_a_process_holds():
    # a child that holds 64 MiB of touched memory reads at least that much, its peak no lower
    child = subprocess.Popen([sys.executable, "-c", "import sys; b = bytearray(64 << 20); print(1, flush=True); "
                              "sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "1"
        held = memory_kib(child.pid)
        assert held["VmRSS"] >= 64 * 1024 and held["VmHWM"] >= held["VmRSS"]
        assert memory_kib(os.getpid())["VmRSS"] > 0
    finally:
        child.stdin.close()
        child.wait(10)
    assert memory_kib(child.pid) == {}  # gone: nothing to read
