"""Keeping the memory an assessment frees, so the next one does not fault it in again.

An assessment at 1000 rollouts allocates a few arrays of megabytes (the paths alone are 3000 x 250
int32, 3 MB) while the last assessment's are still alive. glibc serves blocks that large from fresh
mmap pages and starts serving them from the heap only after such a block has been freed (its mmap
threshold adapts), and it gives the top of the heap back to the system once enough of it is free. So
a new core's first re-assessments fault in megabytes of new pages: measured at 1000 rollouts, 5.7-6.4
ms against 3.6 ms for the later ones (docs/speed.md, "The first re-assessment of a mission"). Fixed
thresholds make the heap serve them, and keep what it served; the warm-up then grows it once to what
an assessment holds live, before the first frame. The usual practice for real-time processes (fix the
allocator, pre-fault the heap before the loop starts), without locking memory, which needs privileges.

Only glibc has these knobs; elsewhere (musl, macOS) nothing changes and `keep_freed_memory` says so.
"""
from __future__ import annotations

import ctypes

# mallopt's parameters (malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
# blocks from this size up still come from mmap (and go back to the system when freed): the largest glibc
# accepts on 32-bit systems (half its heap size there), far above anything an assessment allocates
MMAP_FROM = 16 << 20
# free memory at the top of the heap up to this much stays with the process
TRIM_FROM = 128 << 20

_done: list[bool] = []


def keep_freed_memory() -> bool:
    """Fix glibc's mmap and trim thresholds for this process (once); whether they were set."""
    if not _done:
        _done.append(_set())
    return _done[0]


def _set() -> bool:
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library the process runs on
    except (OSError, AttributeError):  # no mallopt: not glibc
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # mallopt returns 1 on success; musl's stub returns 0 and changes nothing
    return mallopt(M_MMAP_THRESHOLD, MMAP_FROM) == 1 and mallopt(M_TRIM_THRESHOLD, TRIM_FROM) == 1
