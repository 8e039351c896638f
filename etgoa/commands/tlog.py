"""`etgoa tlog FILE`: print a telemetry log (.tlog) decoded with our dialect, one line per frame.

With the SITL's FILE.links beside it each line says the direction (in: the vehicle received it, out:
it sent it) and the links; a frame sent on several links at once is one line naming them all.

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
    index: int = -1  # the record's place in the file, undecodable ones counted (what the .links file follows)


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
        yield TlogRecord(t_us, m, stats.records - 1)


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


def read_links(path: Path) -> tuple[list[str], bytes] | None:
    """The link names and the (link, direction) byte pairs of a tlog's `.links` file, or None without
    one (etgoa_msgs/mavlink/tlog.py; only the SITL writes it). A damaged one is a TlogError."""
    from etgoa.records.record_files import MAX_TLOG_BYTES, RecordFileError, read_regular
    from etgoa_msgs.mavlink.tlog import LINKS_MAGIC

    if not path.exists():
        return None
    try:
        buf = read_regular(path, MAX_TLOG_BYTES)
    except RecordFileError as e:
        raise TlogError(str(e)) from None
    head, _, pairs = buf.partition(b"\n")
    if not head.startswith(LINKS_MAGIC):
        raise TlogError(f"{path}: line 1: not an ETGOA-LINKS file")
    return head[len(LINKS_MAGIC):].decode("utf-8", "replace").split(","), pairs


def _link_of(links, index: int) -> tuple[str, str]:
    from etgoa_msgs.mavlink.tlog import DIRECTIONS

    if links is None or index < 0 or 2 * index + 1 >= len(links[1]):
        return "?", "?"
    names, pairs = links
    link, direction = pairs[2 * index], pairs[2 * index + 1]
    return (names[link] if link < len(names) else str(link)), (DIRECTIONS[direction] if direction < 2 else "?")


SAME_SEND_WINDOW = 8  # records: the copies of one send sit together, with at most a few frames between them
SAME_SEND_US = 250_000  # far below the 1 s between two identical heartbeats, far above a busy loop's delay


def _content(m) -> tuple:
    return m.get_msgId(), m.get_srcSystem(), m.get_srcComponent(), bytes(m.get_payload())


def lines_once(records, links):
    """Records as (record, direction, [links]): a message the vehicle sent on several links at once is
    one entry naming them all. The tlog holds what crossed each wire, one record per link, close
    together (another frame may come between them on a busy machine); each link numbers its frames
    itself, so the copies differ in their sequence byte (and CRC) but not in sender, id and payload.
    A copy joins an entry still open (among the last SAME_SEND_WINDOW, within SAME_SEND_US) that has
    the same content and direction and does not name its link yet: a heartbeat repeated on one link
    stays two entries."""
    open_entries: list[list] = []  # [record, direction, links], oldest first, not yet printed
    for rec in records:
        name, direction = _link_of(links, rec.index)
        key = _content(rec.msg)
        for entry in open_entries:
            held, held_dir, held_links = entry
            if (held_dir == direction and name not in held_links and name != "?"
                    and rec.t_us - held.t_us <= SAME_SEND_US and _content(held.msg) == key):
                held_links.append(name)
                break
        else:
            open_entries.append([rec, direction, [name]])
        while len(open_entries) > SAME_SEND_WINDOW:
            yield tuple(open_entries.pop(0))
    for entry in open_entries:
        yield tuple(entry)


def configure(p):
    p.add_argument("file", help="a .tlog (etgoa sitl --tlog PATH; etgoa run writes OUT/sitl.tlog)")
    p.add_argument("--types", help="only these messages, e.g. ETGOA_SENSOR,STATUSTEXT (comma-separated)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per line: t (s since the Unix epoch), direction, links, sys, comp, type, fields")
    p.add_argument("--links", type=Path, default=None,
                   help="the tlog's link and direction file (default: FILE.links when it exists)")


def main(args) -> int:
    types = {t.strip().upper() for t in args.types.split(",") if t.strip()} if args.types else None
    stats = TlogStats()
    t0 = None
    try:
        links = read_links(args.links or Path(f"{args.file}.links"))
        for rec, direction, on in lines_once(read_tlog(args.file, stats), links):
            m = rec.msg
            t0 = rec.t_us if t0 is None else t0  # times are from the log's first record, filtered or not
            name = m.get_type()
            if types is not None and name not in types:
                continue
            fields = fields_of(m)
            if args.json:
                print(json.dumps({"t": rec.t_us / 1e6, "direction": direction, "links": on, "sys": m.get_srcSystem(),
                                  "comp": m.get_srcComponent(), "type": name, "fields": fields}, separators=(",", ":")))
            else:
                text = " ".join(f"{k}={v}" for k, v in fields.items())
                where = f" {direction:<3} {'+'.join(on):<14}" if links is not None else ""  # no .links: as recorded
                print(f"{(rec.t_us - t0) / 1e6:9.3f}{where} {m.get_srcSystem():3d}/{m.get_srcComponent():<3d} {name} {text}")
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
