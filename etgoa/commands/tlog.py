"""`etgoa tlog FILE`: print a telemetry log (.tlog) decoded with our dialect, one line per message.

A record is an 8-byte big-endian microsecond timestamp followed by one raw MAVLink frame
(etgoa_msgs/mavlink/tlog.py). The frame's length is read from its own header, so a record whose
frame does not decode (a foreign id, a bad CRC) is counted and skipped, never a reason to
lose the records after it. `read_tlog` is also what `etgoa replay` and `etgoa plot` read.
"""
from __future__ import annotations

import json
import math
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

_TS = struct.Struct(">Q")
_V2, _V1 = 0xFD, 0xFE
_SIGNED = 0x01  # MAVLink 2 incompat flag: a 13-byte signature follows the CRC


class TlogError(ValueError):
    """A file that is not a tlog (the message names the file and the offset)."""


@dataclass
class TlogRecord:
    t_us: int  # the recorder's wall clock, microseconds since the Unix epoch
    msg: object  # the decoded message (pymavlink MAVLink_message of etgoa_msgs.mavlink.etgoa)


@dataclass
class TlogStats:
    records: int = 0
    undecoded: int = 0  # frames our dialect could not decode (unknown id, bad CRC)
    cut: str = ""  # why the last record was skipped: the recorder was stopped mid-record


def _frame_length(buf: bytes, pos: int) -> int:
    """The length of the frame starting at `pos` (0 when it does not start with a MAVLink marker)."""
    if pos >= len(buf):
        return 0
    if buf[pos] == _V2 and pos + 3 <= len(buf):
        return 10 + buf[pos + 1] + 2 + (13 if buf[pos + 2] & _SIGNED else 0)
    if buf[pos] == _V1 and pos + 2 <= len(buf):
        return 6 + buf[pos + 1] + 2
    return 0


def read_tlog(path: str | Path, stats: TlogStats | None = None):
    """Yield the records of a tlog in file order; raises TlogError on a file that is not one."""
    from etgoa_msgs.mavlink import etgoa as mav

    from etgoa.records.record_files import MAX_TLOG_BYTES, RecordFileError, read_regular

    stats = stats if stats is not None else TlogStats()
    try:
        buf = read_regular(path, MAX_TLOG_BYTES)
    except RecordFileError as e:
        raise TlogError(str(e)) from None
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    pos = 0
    while pos < len(buf):
        if pos + _TS.size > len(buf):
            stats.cut = f"{path}: last record cut short at byte {pos} (a timestamp needs 8 bytes); skipped"
            return
        (t_us,) = _TS.unpack_from(buf, pos)
        size = _frame_length(buf, pos + _TS.size)
        if size == 0:
            raise TlogError(f"{path}: no MAVLink frame at byte {pos + _TS.size} (not a tlog, or a corrupt one)")
        frame = buf[pos + _TS.size: pos + _TS.size + size]
        if len(frame) < size:
            stats.cut = (f"{path}: last frame cut short at byte {pos + _TS.size} ({len(frame)} of {size} bytes); "
                         "skipped, the rest used")
            return
        pos += _TS.size + size
        stats.records += 1
        try:
            m = parser.decode(bytearray(frame))
        except Exception:  # noqa: BLE001 - pymavlink raises MAVError and struct errors alike
            m = None
        if m is None or m.get_type() == "BAD_DATA":
            stats.undecoded += 1
            continue
        yield TlogRecord(t_us, m)


def fields_of(m) -> dict:
    """A message's fields as plain JSON-safe values (text decoded, NaN as None)."""
    out = {}
    for name in m.get_fieldnames():
        v = getattr(m, name)
        if isinstance(v, bytes):
            v = v.decode("utf-8", "replace").rstrip("\x00")
        elif isinstance(v, float) and not math.isfinite(v):
            v = None
        elif isinstance(v, (list, tuple)):
            v = [None if isinstance(x, float) and not math.isfinite(x) else x for x in v]
        out[name] = v
    return out


def configure(p):
    p.add_argument("file", help="a .tlog (etgoa sitl --tlog PATH; etgoa run writes OUT/sitl.tlog)")
    p.add_argument("--types", help="only these messages, e.g. ETGOA_SENSOR,STATUSTEXT (comma-separated)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per line: t (s since the Unix epoch), sys, comp, type, fields")


def main(args) -> int:
    types = {t.strip().upper() for t in args.types.split(",") if t.strip()} if args.types else None
    stats = TlogStats()
    t0 = None
    try:
        for rec in read_tlog(args.file, stats):
            m = rec.msg
            t0 = rec.t_us if t0 is None else t0  # times are from the log's first record, filtered or not
            name = m.get_type()
            if types is not None and name not in types:
                continue
            fields = fields_of(m)
            if args.json:
                print(json.dumps({"t": rec.t_us / 1e6, "sys": m.get_srcSystem(), "comp": m.get_srcComponent(),
                                  "type": name, "fields": fields}, separators=(",", ":")))
            else:
                text = " ".join(f"{k}={v}" for k, v in fields.items())
                print(f"{(rec.t_us - t0) / 1e6:9.3f} {m.get_srcSystem():3d}/{m.get_srcComponent():<3d} {name} {text}")
    except TlogError as e:
        print(f"etgoa tlog: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `etgoa tlog FILE | head`
        sys.stderr.close()
        return 0
    if stats.cut:
        print(f"etgoa tlog: warning: {stats.cut}", file=sys.stderr)
    if stats.undecoded:
        print(f"etgoa tlog: {args.file}: {stats.undecoded} of {stats.records} frames not decodable with the "
              f"etgoa dialect (skipped)", file=sys.stderr)
    return 0
