"""`etgoa foxglove`: the zenoh feed of every vehicle, live on a Foxglove WebSocket server.

Open Foxglove (or Lichtblick) on "Foxglove WebSocket", ws://127.0.0.1:8765, and load
docs/foxglove-layout.json: the topics are the record's (`/<vehicle>/<channel>`, JSON with the
channel's JSON Schema, docs/records.md), so one layout serves a live mission and a recorded one.
The server binds to loopback unless `--host` says otherwise: it has no authentication.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.zenoh_config import add_zenoh_arguments
from etgoa.records import event_log
from etgoa.records import mcap_format as fmt
from etgoa.records.feed_messages import FeedMessages


class FoxgloveBridge:
    """Feed messages in (`publish`), Foxglove channels out, one per vehicle and channel, made
    when the first message of it arrives."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "etgoa"):
        try:
            import foxglove
        except ImportError:
            raise RuntimeError("etgoa foxglove needs foxglove-sdk: pip install 'etgoa[records]'") from None
        self._fg = foxglove
        self.context = foxglove.Context()  # its own: nothing else in the process logs to this server
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        self._channels: dict[str, object] = {}
        self.feed = FeedMessages()
        self.counts: dict[str, int] = {}

    @property
    def port(self) -> int:
        return self.server.port

    def _channel(self, vehicle: str, channel: str):
        topic = fmt.feed_topic(vehicle, channel)
        if topic not in self._channels:
            if channel == event_log.LOG_CHANNEL:  # the events again, as foxglove.Log, for the Log panel
                schema = self._fg.Schema(name=event_log.SCHEMA_NAME, encoding=fmt.SCHEMA_ENCODING,
                                         data=event_log.schema_bytes())
            else:
                schema = self._fg.Schema(name=fmt.json_schema(channel)["$id"], encoding=fmt.SCHEMA_ENCODING,
                                         data=fmt.schema_bytes(channel))
            self._channels[topic] = self._fg.Channel(topic, schema=schema, message_encoding=fmt.MESSAGE_ENCODING,
                                                     context=self.context,
                                                     metadata={"vehicle": vehicle, "channel": channel})
        return self._channels[topic]

    def publish(self, message) -> int:
        """Log the feed messages a ground-station `Message` carries; how many were new."""
        n = 0
        for vehicle, channel, payload, received in self.feed.of(message):
            self._channel(vehicle, channel).log(fmt.encode(payload), log_time=int(received * 1e9))
            topic = fmt.feed_topic(vehicle, channel)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            n += 1
            if channel == "event":
                self._channel(vehicle, event_log.LOG_CHANNEL).log(
                    fmt.encode(event_log.event_log(vehicle, payload, received)), log_time=int(received * 1e9))
        return n

    def close(self) -> None:
        for channel in self._channels.values():
            channel.close()
        self.server.stop()


def configure(parser: argparse.ArgumentParser) -> None:
    add_zenoh_arguments(parser)
    parser.add_argument("--vehicle", default="*", metavar="ID|*", help="serve one vehicle (default: all)")
    parser.add_argument("--prefix", default=fs.DEFAULT_PREFIX, help="root key prefix (default: etgoa)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address the WebSocket server binds to (default loopback: it has no authentication)")
    parser.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765, 0 for any free one)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")


def main(args: argparse.Namespace) -> int:
    from etgoa.ground_station import GroundStation, connect, feed_target, install_signal_handlers, messages

    try:
        settings, config, prefix, vehicle = feed_target(args)
    except ValueError as exc:
        print(f"etgoa foxglove: {exc}", file=sys.stderr)
        return 2
    try:
        bridge = FoxgloveBridge(args.host, args.port)
    except (RuntimeError, OSError) as exc:
        print(f"etgoa foxglove: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    restore = install_signal_handlers(stop)
    deadline = time.monotonic() + args.duration if args.duration is not None else None
    session = station = None
    try:
        print(f"etgoa foxglove: serving {prefix}/{vehicle} on ws://{args.host}:{bridge.port} "
              f"(zenoh {settings.describe()})", flush=True)
        session = connect(config, settings.describe(), stop, deadline)
        if session is None:
            return 0 if stop.is_set() else 1
        station = GroundStation(session, prefix, vehicle).start()
        for message in messages(station, stop, deadline):
            bridge.publish(message)
        return 0
    finally:
        if station is not None:
            station.close()
        if session is not None:
            session.close()
        bridge.close()
        restore()
