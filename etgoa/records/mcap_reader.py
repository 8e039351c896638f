"""Reading a run's MCAP record, whole or cut short (layout: etgoa/records/mcap_format.py).

Read front to back with mcap's stream reader rather than through the summary, because a writer
killed mid-run never wrote one: every record up to the first that is cut off (or fails its CRC)
is returned and `complete` says whether the footer was reached.
"""
from __future__ import annotations

import base64
import json
from dataclasses import dataclass, field
from pathlib import Path

from etgoa.records import mcap_format as fmt

from etgoa.records.record_files import RecordFileError


class McapRecordError(RecordFileError):
    """A file that is not an MCAP record at all (the message names it)."""


@dataclass
class McapMessage:
    topic: str
    log_time_ns: int
    data: bytes
    channel_metadata: dict

    def json(self, path="") -> dict:
        from etgoa.records.record_files import RecordFileError, json_object

        try:
            return json_object(self.data, f"{path}: {self.topic} message at log time {self.log_time_ns} ns")
        except RecordFileError as e:
            raise McapRecordError(str(e)) from None


@dataclass
class McapContents:
    path: Path
    messages: list[McapMessage] = field(default_factory=list)  # in file order
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # id -> name, encoding, data
    channels: dict[int, tuple] = field(default_factory=dict)  # id -> topic, schema id, encoding, metadata
    metadata: dict[str, dict] = field(default_factory=dict)  # name -> {key: decoded JSON value}
    complete: bool = False  # the footer was read: nothing was cut off
    error: str | None = None  # why reading stopped early

    def feed(self) -> list[tuple[str, str, dict]]:
        """(vehicle, channel, payload) of every feed message, in file order."""
        out = []
        for m in self.messages:
            parts = fmt.feed_channel(m.topic)
            if parts is not None:
                out.append((parts[0], parts[1], m.json(self.path)))
        return out

    def frames(self) -> list[tuple[int, dict]]:
        """(t_us, body) of every MAVLink frame (body as mcap_format.FRAME_SCHEMA), in file order."""
        return [(m.log_time_ns // 1000, m.json(self.path)) for m in self.messages if m.topic.startswith("/mavlink/")]


def read_record(path: str | Path, validate_crcs: bool = True) -> McapContents:
    """Everything readable in the MCAP file at `path`; raises McapRecordError if it is not MCAP."""
    try:
        from mcap.exceptions import McapError
        from mcap.records import Channel, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader
    except ImportError:
        raise RuntimeError(fmt.MISSING) from None
    out = McapContents(Path(path))
    from etgoa.records.record_files import MAX_MCAP_BYTES, RecordFileError, open_regular

    try:
        f = open_regular(path, MAX_MCAP_BYTES)
    except RecordFileError as e:
        raise McapRecordError(str(e)) from None
    with f:
        reader = StreamReader(f, validate_crcs=validate_crcs, record_size_limit=MAX_MCAP_BYTES)
        try:
            for r in reader.records:
                if isinstance(r, Schema):
                    out.schemas[r.id] = (r.name, r.encoding, bytes(r.data))
                elif isinstance(r, Channel):
                    out.channels[r.id] = (r.topic, r.schema_id, r.message_encoding, dict(r.metadata))
                elif isinstance(r, Message):
                    ch = out.channels.get(r.channel_id)
                    if ch is not None:
                        out.messages.append(McapMessage(ch[0], r.log_time, bytes(r.data), ch[3]))
                elif isinstance(r, Metadata):
                    out.metadata[r.name] = {k: _json(v) for k, v in r.metadata.items()}
                elif isinstance(r, Footer):
                    out.complete = True
        except McapError as e:  # cut off (EndOfFile), a bad CRC, a bad magic
            if not out.schemas and not out.messages and type(e).__name__ == "InvalidMagic":
                raise McapRecordError(f"{path}: not an MCAP file") from None
            out.error = f"{type(e).__name__}: {e}"
        except (ValueError, EOFError, OSError, RecursionError) as e:  # a chunk cut short decompresses to garbage
            out.error = f"{type(e).__name__}: {e}"
    return out


def _json(text: str):
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        return text


def tlog_records(contents: McapContents, links: tuple[str, ...] | None = None):
    """The recorded MAVLink frames as `etgoa tlog` records (`TlogRecord`), in recorded order, decoded
    again from their bytes with the dialect, so replay reads the wire and not the JSON of it."""
    from etgoa.commands.tlog import TlogRecord
    from etgoa_msgs.mavlink import etgoa as mav

    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    for t_us, body in contents.frames():
        if not isinstance(body, dict) or (links is not None and body.get("link") not in links):
            continue
        try:
            m = parser.decode(bytearray(base64.b64decode(body["frame"])))
        except Exception:  # noqa: BLE001 - pymavlink raises MAVError and struct errors alike
            continue
        if m is not None and m.get_type() != "BAD_DATA":
            yield TlogRecord(t_us, m)
