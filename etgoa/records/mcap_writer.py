"""Writing a run's MCAP record incrementally (layout: etgoa/records/mcap_format.py).

Chunks are closed every `flush_s` seconds (and whenever one passes `chunk_size`) and handed to
the OS at once, so a writer killed mid-run leaves a file whose every whole chunk reads back
(`mcap_reader.read_record`); only the summary at the end, and the last open chunk, are lost.
"""
from __future__ import annotations

import base64
import json
import time
from pathlib import Path

from etgoa.records import event_log
from etgoa.records import mcap_format as fmt


def _writer_module():
    try:
        from mcap.writer import CompressionType, Writer
    except ImportError:
        raise RuntimeError(fmt.MISSING) from None
    return Writer, CompressionType


class McapRecordWriter:
    """`feed(...)` and `frame(...)` add messages; `close()` writes the summary."""

    def __init__(self, path: str | Path, metadata: dict | None = None, *, flush_s: float = 1.0,
                 chunk_size: int = 256 * 1024, clock=time.monotonic):
        Writer, CompressionType = _writer_module()
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._w = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile=fmt.PROFILE, library="etgoa")
        self._schemas: dict[str | None, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.counts: dict[str, int] = {}  # per topic
        self._clock, self.flush_s = clock, flush_s
        self._last_flush = clock()
        if metadata:
            self._w.add_metadata(fmt.RUN_METADATA, {k: json.dumps(v) for k, v in metadata.items()})
        self._file.flush()

    def _schema(self, channel: str | None) -> int:
        if channel not in self._schemas:
            if channel == event_log.LOG_CHANNEL:  # the events again, as foxglove.Log (event_log.py)
                name, data = event_log.SCHEMA_NAME, event_log.schema_bytes()
            else:
                name = fmt.FRAME_SCHEMA_NAME if channel is None else fmt.json_schema(channel)["$id"]
                data = fmt.schema_bytes(channel)
            self._schemas[channel] = self._w.register_schema(name, fmt.SCHEMA_ENCODING, data)
        return self._schemas[channel]

    def _channel(self, topic: str, schema_of: str | None, metadata: dict) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._w.register_channel(topic, fmt.MESSAGE_ENCODING, self._schema(schema_of),
                                                             {k: str(v) for k, v in metadata.items()})
        return self._channels[topic]

    def _add(self, channel_id: int, topic: str, log_ns: int, publish_ns: int, data: bytes) -> None:
        seq = self._seq[channel_id] = self._seq.get(channel_id, 0) + 1
        self._w.add_message(channel_id, log_time=log_ns, data=data, publish_time=publish_ns, sequence=seq)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.maybe_flush()

    def feed(self, vehicle: str, channel: str, payload: dict, received: float) -> None:
        """A feed message as published; logged at `received` (unix s), published at its own `time`."""
        if channel not in fmt.FEED_CHANNELS:
            return
        topic = fmt.feed_topic(vehicle, channel)
        cid = self._channel(topic, channel, {"vehicle": vehicle, "channel": channel})
        sent = payload.get("time")
        sent = float(sent) if isinstance(sent, (int, float)) and not isinstance(sent, bool) else received
        self._add(cid, topic, int(received * 1e9), int(sent * 1e9), fmt.encode(payload))
        if channel == "event":
            topic = event_log.log_topic(vehicle)
            cid = self._channel(topic, event_log.LOG_CHANNEL, {"vehicle": vehicle, "channel": event_log.LOG_CHANNEL})
            self._add(cid, topic, int(received * 1e9), int(sent * 1e9),
                      fmt.encode(event_log.event_log(vehicle, payload, received)))

    def frame(self, t_us: int, link_id: int, link: str, direction: str, frame: bytes, msg=None,
              seen_by: str = "sitl") -> None:
        """One raw MAVLink frame (`msg`: its decoded message, or None when it did not decode)."""
        from etgoa.commands.tlog import fields_of

        topic = fmt.frame_topic(link, direction)
        cid = self._channel(topic, None, {"link": link, "link_id": link_id, "direction": direction,
                                          "seen_by": seen_by})
        body = {"link": link, "link_id": link_id, "direction": direction, "seen_by": seen_by,
                "sys": None, "comp": None, "seq": None, "msgid": None, "type": None, "fields": None,
                "frame": base64.b64encode(frame).decode("ascii")}
        if msg is not None:
            body.update(sys=msg.get_srcSystem(), comp=msg.get_srcComponent(), seq=msg.get_seq(),
                        msgid=msg.get_msgId(), type=msg.get_type(), fields=fields_of(msg))
        self._add(cid, topic, t_us * 1000, t_us * 1000, fmt.encode(body))  # exact: the tlog's microseconds

    def maybe_flush(self, force: bool = False) -> None:
        now = self._clock()
        if force or now - self._last_flush >= self.flush_s:
            self._w.flush()  # closes the chunk and flushes the file: what the OS has survives a SIGKILL
            self._last_flush = now

    def close(self) -> None:
        if self._file.closed:
            return
        self._w.finish()
        self._file.close()
