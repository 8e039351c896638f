"""`etgoa run`'s recorder: the feed (from the run's zenoh router) and the SITL's frames (from its
tlog, as it grows) written into one MCAP file while the run goes on.

It subscribes on the router before the companion exists, so it sees every message the feed
routes; a vehicle's `status` reply only fills in what it still missed (a message is known by its
channel and seq). The tlog is read from where it was left, whole records only, and each record
paired with its link and direction from the SITL's `--tlog-links` file.
"""
from __future__ import annotations

import struct
import threading
import time
from pathlib import Path

from etgoa_msgs.mavlink.tlog import DIRECTIONS, LINKS_MAGIC
from etgoa.records import mcap_format as fmt
from etgoa.records.feed_messages import FeedMessages
from etgoa.records.mcap_writer import McapRecordWriter

_TS = struct.Struct(">Q")


class TlogTail:
    """New whole records of a growing tlog, each with its link and direction."""

    def __init__(self, tlog: Path, links: Path):
        from etgoa_msgs.mavlink import etgoa as mav

        self.tlog, self.links = tlog, links
        self._buf, self._pos = b"", 0
        self._link_buf, self._link_pos = b"", 0
        self.names: list[str] | None = None
        self.records = 0
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True

    def _grow(self, path: Path, pos: int) -> bytes:
        try:
            with open(path, "rb") as f:
                f.seek(pos)
                return f.read()
        except OSError:  # not created yet
            return b""

    def read(self):
        """Yield (t_us, link_id, link name, direction, frame, decoded message or None)."""
        from etgoa.commands.tlog import _frame_length

        new = self._grow(self.links, self._link_pos)
        self._link_pos += len(new)
        self._link_buf += new
        if self.names is None:
            end = self._link_buf.find(b"\n")
            if end < 0:
                return
            head = self._link_buf[:end]
            if not head.startswith(LINKS_MAGIC):
                raise ValueError(f"{self.links}: not a links file")
            self.names = head[len(LINKS_MAGIC):].decode().split(",")
            self._link_buf = self._link_buf[end + 1:]
        new = self._grow(self.tlog, self._pos)
        self._pos += len(new)
        self._buf += new
        at = 0
        while len(self._link_buf) >= 2:  # a link entry is written after its frame, flushed before it
            size = _frame_length(self._buf, at + _TS.size)
            if size == 0 or at + _TS.size + size > len(self._buf):
                break
            (t_us,) = _TS.unpack_from(self._buf, at)
            frame = self._buf[at + _TS.size: at + _TS.size + size]
            at += _TS.size + size
            link, direction = self._link_buf[0], self._link_buf[1]
            self._link_buf = self._link_buf[2:]
            self.records += 1
            try:
                msg = self._parser.decode(bytearray(frame))
            except Exception:  # noqa: BLE001 - undecodable frames are recorded as bytes alone
                msg = None
            if msg is not None and msg.get_type() == "BAD_DATA":
                msg = None
            name = self.names[link] if link < len(self.names) else f"link{link}"
            yield t_us, link, name, DIRECTIONS[direction & 1], frame, msg
        self._buf = self._buf[at:]


class RunRecorder:
    """Records while started; `stop()` drains the tlog, writes the summary and closes the file."""

    def __init__(self, path: Path, session, prefix: str, vehicle: str, *, tlog: Path, links: Path,
                 metadata: dict | None = None, flush_s: float = 1.0):
        from etgoa.ground_station import GroundStation

        self.writer = McapRecordWriter(path, metadata, flush_s=flush_s)
        self.tail = TlogTail(tlog, links)
        self.station = GroundStation(session, prefix, vehicle, warn=lambda text: None)
        self.feed = FeedMessages()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="etgoa-recorder", daemon=True)
        self.error: str | None = None

    def start(self) -> "RunRecorder":
        self.station.start()
        self._thread.start()
        return self

    def _run(self) -> None:
        next_tail = 0.0
        try:
            while not self._stop.is_set():
                message = self.station.get(timeout=0.1)
                with self._lock:
                    if message is not None:
                        self._message(message)
                    if time.monotonic() >= next_tail:
                        self._frames()
                        next_tail = time.monotonic() + 0.2
                    self.writer.maybe_flush()
        except Exception as e:  # the run goes on without its MCAP; the reason is reported at the end
            self.error = f"{type(e).__name__}: {e}"

    def _message(self, message) -> None:
        for vehicle, channel, payload, received in self.feed.of(message):
            self.writer.feed(vehicle, channel, payload, received)

    def _frames(self) -> None:
        for t_us, link_id, name, direction, frame, msg in self.tail.read():
            self.writer.frame(t_us, link_id, name, direction, frame, msg)

    def stop(self) -> str | None:
        """Finish the file; the error that stopped recording early, if any."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.station.close()
        with self._lock:
            try:
                if self.error is None:
                    self._frames()
            except Exception as e:
                self.error = f"{type(e).__name__}: {e}"
            self.writer.close()
        return self.error

    @property
    def counts(self) -> dict[str, int]:
        return dict(self.writer.counts)


def topics_summary(counts: dict[str, int]) -> str:
    feed = sum(n for t, n in counts.items() if fmt.feed_channel(t))
    frames = sum(n for t, n in counts.items() if t.startswith("/mavlink/"))
    return f"{feed} feed messages, {frames} MAVLink frames"
