"""Loading spec files: regular files only, at most MAX_FILE_BYTES, UTF-8; one-line problems otherwise.

A FIFO would block the reader and /dev/zero would fill memory, so the file is opened without
blocking, checked to be a regular file, and read with a size cap.
"""
from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

from mission_specs.parse import parse_spec
from mission_specs.schema import MAX_FILE_BYTES, MissionSpec, SpecError


def _read_capped(p: str) -> bytes:
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise SpecError([f"{p}: <file>: no such file"]) from None
    except IsADirectoryError:
        raise SpecError([f"{p}: <file>: is a directory, not a spec file"]) from None
    except PermissionError:
        raise SpecError([f"{p}: <file>: cannot read: permission denied"]) from None
    except OSError as e:
        raise SpecError([f"{p}: <file>: cannot read: {e.strerror or e}"]) from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise SpecError([f"{p}: <file>: is a directory, not a spec file"])
        if not stat.S_ISREG(mode):
            raise SpecError([f"{p}: <file>: not a regular file (a device, FIFO or socket), not a spec file"])
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:
            b = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not b:
                break
            chunks.append(b)
            size += len(b)
        if size > MAX_FILE_BYTES:
            raise SpecError([f"{p}: <file>: larger than {MAX_FILE_BYTES} bytes, too large for a spec file"])
        return b"".join(chunks)
    except OSError as e:
        raise SpecError([f"{p}: <file>: cannot read: {e.strerror or e}"]) from None
    finally:
        os.close(fd)


def load_spec(path: str | Path) -> MissionSpec:
    """Load a spec file; raises SpecError (one line per problem) for unreadable or invalid files."""
    p = str(path)
    data = _read_capped(p)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise SpecError([f"{p}:{line}: <file>: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}); "
                         "a spec is a TOML text file"]) from None
    return parse_spec(text, p)


def load_spec_or_report(path, stream=None):
    """For commands: the spec, or None after printing one line per problem (the caller exits 2)."""
    try:
        return load_spec(path)
    except SpecError as e:
        for line in e.problems:
            print(line, file=stream or sys.stderr)
        return None
