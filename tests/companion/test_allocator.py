"""`companion.allocator`: after `keep_freed_memory`, a block of an assessment's size that was freed is
served again without faulting in new pages (checked by the process's minor page faults, in a fresh
process: the allocator's state is the process's)."""
import platform
import subprocess
import sys

import pytest

from tests.support import ROOT

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the thresholds are glibc's")

CODE = """
import resource, sys
import numpy as np
from companion.allocator import keep_freed_memory

if sys.argv[1] == "keep":
    assert keep_freed_memory() and keep_freed_memory()  # the second call only answers
def cycle():  # what an assessment does with its 3 MB of paths: allocate, write, free
    a = np.empty(3 << 20, np.uint8)
    a[::4096] = 1
    del a
cycle()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
cycle()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", CODE, mode], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


def test_a_freed_block_is_served_again_without_new_pages():
    # 3 MB is 768 pages; a few faults may come from elsewhere in the interpreter
    assert _faults("keep") < 64


def test_without_it_glibc_faults_the_second_block_in_again():
    """What the module is for: glibc's own adaptive thresholds serve the second block from new heap pages
    (if a glibc ever stops doing so, the module may go)."""
    assert _faults("default") > 512
