"""Where `etgoa gcs` writes: `--json` lines, a redrawn table on a terminal, or plain lines
for a log, and `--record` appending every message.

A log gets the things that happen (vehicles coming and going, events) as they arrive, plus
the whole view every `refresh` s; a terminal only the redrawn table, which already shows them.
"""
from __future__ import annotations

import os
import shutil
import time
from typing import TextIO

from etgoa_msgs import feed_schema as fs
from etgoa.feed_text import event_text
from etgoa.feed_view import FleetView, Message


class Record:
    """`--record`: appended line by line, and rotated once it passes `max_bytes` (FILE -> FILE.1 ->
    ... -> FILE.<keep>, the oldest deleted), so a flood fills at most (keep + 1) * max_bytes of disk."""

    def __init__(self, path: str, max_bytes: int | None = 100 * 2**20, keep: int = 2):
        self.path, self.max_bytes, self.keep = path, max_bytes, max(0, keep)
        self.rotations = 0
        self._file = open(path, "a", encoding="utf-8")
        self._size = self._file.tell()

    def write(self, line: str) -> None:
        data = line + "\n"
        if self.max_bytes is not None and self._size and self._size + len(data.encode()) > self.max_bytes:
            self._rotate()
        self._file.write(data)
        self._file.flush()
        self._size += len(data.encode())

    def _rotate(self) -> None:
        self._file.close()
        if self.keep == 0:
            os.remove(self.path)
        for n in range(self.keep, 0, -1):
            older = self.path if n == 1 else f"{self.path}.{n - 1}"
            if os.path.exists(older):
                os.replace(older, f"{self.path}.{n}")
        self._file = open(self.path, "a", encoding="utf-8")
        self._size = 0
        self.rotations += 1

    def close(self) -> None:
        self._file.close()


class Output:
    """Where the messages and the view go: --json lines, a terminal table or plain lines, --record."""

    def __init__(self, stream: TextIO, *, as_json: bool, record: str | None, refresh: float | None,
                 describe: str = "", record_max_bytes: int | None = 100 * 2**20, record_keep: int = 2):
        self.stream = stream
        self.as_json = as_json
        self.tty = stream.isatty() and not as_json
        self.refresh = refresh if refresh is not None else (0.5 if self.tty else 2.0)
        self.describe = describe
        self.record = Record(record, record_max_bytes, record_keep) if record else None
        self._shown_version = -1
        self._next_draw = 0.0

    def message(self, message: Message) -> None:
        line = None
        if self.as_json or self.record:
            line = fs.encode(message.to_json())  # strict JSON: non-finite numbers become null
        if self.record:
            self.record.write(line)
        if self.as_json:
            self.stream.write(line + "\n")
            self.stream.flush()
        elif not self.tty:
            text = _plain_line(message)
            if text:
                self.stream.write(text + "\n")
                self.stream.flush()

    def tick(self, view: FleetView, now: float, final: bool = False) -> None:
        """Draw the view if it changed, at most every `refresh` s; `final`: now, if anything is unshown
        (so the last state is drawn once, never twice)."""
        if self.as_json or view.version == self._shown_version:
            return
        if now < self._next_draw and not final:
            return
        self._next_draw, self._shown_version = now + self.refresh, view.version
        stamp = time.strftime("%H:%M:%S", time.localtime(now))
        if self.tty:
            width = _terminal_width()
            self.stream.write(f"\x1b[H\x1b[J etgoa gcs  {self.describe}  {stamp}\n{view.table(width)}\n")
        else:
            self.stream.write("".join(f"{stamp} | {line}\n" for line in view.lines()))
        self.stream.flush()

    def close(self) -> None:
        if self.record:
            self.record.close()


def _plain_line(message: Message) -> str | None:
    """The lines a log (non-terminal, non-JSON) gets at once: vehicles coming and going, events."""
    stamp = time.strftime("%H:%M:%S", time.localtime(message.received))
    if message.channel == fs.ALIVE:
        return f"{stamp} {message.vehicle} {'appeared' if message.alive else 'gone (liveliness token withdrawn or lost)'}"
    if message.channel == "event" and message.payload is not None:
        return f"{stamp} {message.vehicle} event {event_text(message.payload)}"
    return None


def _terminal_width() -> int:
    """The terminal's columns now (it may have been resized), at least 40."""
    return max(40, shutil.get_terminal_size((120, 24)).columns)
