"""Telemetry log (.tlog): every frame in and out, as MAVProxy writes it and mavlogdump.py reads it.

Record = 8-byte big-endian microseconds since the Unix epoch + the raw frame. pymavlink's
own setup_logfile writes nothing on UDP links, hence this. A frame sent on two links is two
records: the log is what crossed the wire.
"""
from __future__ import annotations

import struct
import time

_TS = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str):
        self._f = open(path, "wb", buffering=1 << 16)

    def record(self, direction: str, frame: bytes) -> None:  # direction is implied by the frame's source
        self._f.write(_TS.pack(int(time.time() * 1e6)) + frame)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()
