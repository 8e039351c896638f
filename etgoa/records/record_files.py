"""Opening a record's files so that no file can hang, exhaust or crash a reader.

Every file of a record (run.json, assessments.jsonl, sitl.tlog, run.mcap) is opened without
blocking and must be a regular file no larger than its cap: a FIFO given as the log would
otherwise block `open()` until a writer came, and a 1 GB sparse file would be read whole. The
caps are far above what a run writes (a 1,000-step demo run: ~3 MB of tlog, ~1 MB of log).
Lines of a JSON-lines file are parsed one by one, so an error names its line; the last line
of a file a writer was cut off in (no final newline) is skipped with a warning instead.
"""
from __future__ import annotations

import json
import os
import stat
from pathlib import Path

MAX_RUN_JSON = 1 << 20
MAX_LOG_BYTES = 64 << 20
MAX_TLOG_BYTES = 256 << 20
MAX_MCAP_BYTES = 256 << 20
MAX_SEED = 2**63 - 1
MAX_STEP = 10**9


class RecordFileError(ValueError):
    """A record file that cannot be read as one; the message names the file (and line)."""


def open_regular(path: str | Path, cap: int):
    """A binary file object for `path`, refused unless it is a regular file of at most `cap` bytes."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise RecordFileError(f"{path}: cannot read: {e.strerror or e}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise RecordFileError(f"{path}: not a regular file (a record is made of plain files)")
    if st.st_size > cap:
        os.close(fd)
        raise RecordFileError(f"{path}: {st.st_size} bytes, more than a record file may hold ({cap})")
    return os.fdopen(fd, "rb")


def read_regular(path: str | Path, cap: int) -> bytes:
    with open_regular(path, cap) as f:
        return f.read(cap + 1)[:cap]  # a file that grew since the check is read no further


def json_object(text: bytes | str, where: str):
    """One strict-JSON value; every way it can fail is one RecordFileError naming `where`."""
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        return json.loads(text, parse_constant=_no_constant)
    except UnicodeDecodeError as e:
        raise RecordFileError(f"{where}: not UTF-8 (byte {e.start})") from None
    except RecursionError:
        raise RecordFileError(f"{where}: nested too deeply") from None
    except ValueError as e:
        raise RecordFileError(f"{where}: not JSON ({e})") from None


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def json_lines(path: str | Path, cap: int = MAX_LOG_BYTES, check=None) -> tuple[list, list[str]]:
    """(values, warnings) of a JSON-lines file; `check(value, where)` may raise RecordFileError."""
    data = read_regular(path, cap)
    lines = data.split(b"\n")
    out, warnings = [], []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{path}: line {n}"
        try:
            value = json_object(line, where)
            if check is not None:
                check(value, where)
        except RecordFileError as e:
            if n == len(lines):  # no newline after it: the writer was cut off mid-line
                warnings.append(f"{where}: cut short ({e.args[0].split(': ', 2)[-1]}); skipped, the rest used")
                continue
            raise
        out.append(value)
    return out, warnings


def whole_number(value, what: str, where: str, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= hi:
        raise RecordFileError(f"{where}: {what} must be a whole number in 0..{hi}, not {value!r:.40}")
    return value


RUN_SENSING = ("etgoa", "obstacle")
RUN_NAVIGATION = ("policy", "straight")


def run_options(m: dict, where: str) -> tuple[str, str | None]:
    """(sensing, navigation) of a run description; records older than these fields ran the defaults."""
    sensing, navigation = m.get("sensing", "etgoa"), m.get("navigation")
    if sensing not in RUN_SENSING:
        raise RecordFileError(f"{where}: `sensing` must be one of {', '.join(RUN_SENSING)}, not {sensing!r:.40}")
    if navigation is not None and navigation not in RUN_NAVIGATION:
        raise RecordFileError(f"{where}: `navigation` must be one of {', '.join(RUN_NAVIGATION)}, not {navigation!r:.40}")
    return sensing, navigation


def run_description(m, where: str) -> tuple[str, int, str | None]:
    """(spec, seed, strategy) of a run.json (or a run.mcap's `run` metadata)."""
    if not isinstance(m, dict):
        raise RecordFileError(f"{where}: not a run description (a JSON object)")
    spec, strategy = m.get("spec"), m.get("strategy")
    if not isinstance(spec, str) or not spec:
        raise RecordFileError(f"{where}: `spec` must be a spec name or path, not {spec!r:.40}")
    if strategy is not None and not isinstance(strategy, str):
        raise RecordFileError(f"{where}: `strategy` must be a name, not {strategy!r:.40}")
    return spec, whole_number(m.get("seed", 0), "`seed`", where, MAX_SEED), strategy
