"""STATUSTEXT with MAVLink 2 chunking: texts over 50 characters go out as several messages
sharing an `id`, numbered by `chunk_seq` (pymavlink's statustext_send silently cuts at 50)."""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect

CHUNK = 50


def statustext(severity: int, text: str, text_id: int) -> list:
    """Messages for one text. text_id (1..65535) links the chunks; a short text uses id 0."""
    raw = text.encode("utf-8", "replace")
    if len(raw) <= CHUNK:
        return [dialect.MAVLink_statustext_message(severity, raw, 0, 0)]
    chunks = [raw[i:i + CHUNK] for i in range(0, len(raw), CHUNK)]
    return [dialect.MAVLink_statustext_message(severity, c, text_id, n) for n, c in enumerate(chunks)]
