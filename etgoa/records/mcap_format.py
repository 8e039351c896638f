"""The MCAP record's layout, shared by its writer and its reader: topics, schemas, encodings.

Feed messages are on `/<vehicle>/<channel>` (assessment, telemetry, event, mission, belief), the
JSON the companion published, with the channel's JSON Schema from etgoa_msgs.feed_types. MAVLink
frames are on `/mavlink/<link>/<in|out>`, one JSON object per frame with the raw bytes (base64)
beside the decoded fields, so a plot panel can read `fields.x` and a script the exact wire bytes;
the direction is the SITL's (out: the vehicle sent it). The run's description is the metadata
record `run` (spec, seed, strategy, vehicle_id, lockstep), each value JSON text.
"""
from __future__ import annotations

import json

from etgoa_msgs import feed_schema as fs
from etgoa_msgs.feed_types import PAYLOADS, json_schema

FEED_CHANNELS = tuple(PAYLOADS)  # assessment, telemetry, event, mission, belief
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
FRAME_SCHEMA_NAME = "etgoa.mavlink_frame/1"
RUN_METADATA = "run"
PROFILE = ""  # no ROS profile: plain JSON channels
MISSING = "records need the mcap package: pip install 'etgoa[records]'"

FRAME_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "$id": FRAME_SCHEMA_NAME,
    "title": "one MAVLink frame as it crossed a link",
    "type": "object",
    "properties": {
        "link": {"type": "string"}, "link_id": {"type": "integer", "minimum": 0},
        "direction": {"enum": ["in", "out"]}, "seen_by": {"type": "string"},
        "sys": {"type": ["integer", "null"]}, "comp": {"type": ["integer", "null"]},
        "seq": {"type": ["integer", "null"]}, "msgid": {"type": ["integer", "null"]},
        "type": {"type": ["string", "null"]}, "fields": {"type": ["object", "null"]},
        "frame": {"type": "string", "contentEncoding": "base64"},
    },
    "required": ["link", "link_id", "direction", "frame"],
}


def feed_topic(vehicle: str, channel: str) -> str:
    return f"/{vehicle}/{channel}"


def frame_topic(link: str, direction: str) -> str:
    return f"/mavlink/{link}/{direction}"


def schema_bytes(channel: str | None) -> bytes:
    """The JSON Schema of a feed channel, or of a MAVLink frame for None."""
    return json.dumps(FRAME_SCHEMA if channel is None else json_schema(channel), sort_keys=True).encode()


def feed_channel(topic: str) -> tuple[str, str] | None:
    """(vehicle, channel) for a feed topic, None for others."""
    parts = topic.strip("/").split("/")
    if len(parts) == 2 and parts[0] != "mavlink" and parts[1] in FEED_CHANNELS:
        return parts[0], parts[1]
    return None


def encode(payload: dict) -> bytes:
    return fs.encode(payload).encode()
