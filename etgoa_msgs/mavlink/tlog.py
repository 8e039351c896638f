"""Telemetry log (.tlog): every frame in and out, as MAVProxy writes it and mavlogdump.py reads it.

Record = 8-byte big-endian microseconds since the Unix epoch + the raw frame. pymavlink's
own setup_logfile writes nothing on UDP links, hence this. A frame sent on two links is two
records: the log is what crossed the wire.

A tlog cannot say which link a frame crossed nor in which direction (stock readers would choke
on anything added to a record), so `links_path` keeps that beside it: one header line
`ETGOA-LINKS 1 name0,name1,...\n`, then two bytes per tlog record, in the same order: the
link's index in that list and 0 for a frame received, 1 for one sent. `etgoa run` reads both
into its MCAP record (etgoa/records/).
"""
from __future__ import annotations

import struct
import time

_TS = struct.Struct(">Q")
LINKS_MAGIC = b"ETGOA-LINKS 1 "
DIRECTIONS = ("in", "out")


class TlogWriter:
    def __init__(self, path: str, links_path: str | None = None, link_names: list[str] | tuple = ()):
        self._f = open(path, "wb", buffering=1 << 16)
        self._links = None
        if links_path is not None:
            if any("," in n or "\n" in n for n in link_names) or len(link_names) > 255:
                raise ValueError(f"link names must not contain ',' or newlines (at most 255): {link_names}")
            self._links = open(links_path, "wb", buffering=1 << 12)
            self._links.write(LINKS_MAGIC + ",".join(link_names).encode() + b"\n")

    def record(self, direction: str, frame: bytes, link: int = 0) -> None:
        self._f.write(_TS.pack(int(time.time() * 1e6)) + frame)
        if self._links is not None:
            self._links.write(bytes((link, DIRECTIONS.index(direction))))

    def on_link(self, link: int):
        """The `Link.on_frame` hook for the link at index `link` of `link_names`."""
        return lambda direction, frame: self.record(direction, frame, link)

    def flush(self) -> None:
        # the tlog first: a reader pairing the two never finds a link entry without its frame
        self._f.flush()
        if self._links is not None:
            self._links.flush()

    def close(self) -> None:
        for f in (self._f, self._links):
            if f is not None and not f.closed:
                f.close()
