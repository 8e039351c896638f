"""MAVLink links: one transport each (UDP, TCP, serial); bytes in -> received records, messages out -> bytes.

A link knows its transport, its peer and its own MAVLink encoder/decoder pair, nothing
about what the messages mean. `parse_url` takes the spellings users already write:

    pymavlink / MAVProxy            MAVSDK                      meaning
    udpin:H:P   udp:H:P   H:P       udp://H:P   udpin://H:P     listen for a UDP client on H:P
    udpout:H:P                      udpout://H:P                send to a UDP client listening on H:P
    tcp:H:P                         tcp://H:P   tcpout://H:P    connect to a TCP server on H:P
    tcpin:H:P                       tcpin://H:P                 be a TCP server on H:P (one client at a time)
    /dev/ttyX,BAUD   serial:/dev/ttyX:BAUD    serial:///dev/ttyX:BAUD     serial port (default 57600 baud)

An empty listening host (`udp://:14540`) is every interface, as in MAVSDK; an empty
connecting host is 127.0.0.1. `UdpLink` is here, the stream links (TCP, serial) in
`etgoa_msgs.mavlink.stream_links`; `etgoa_msgs.mavlink.open_link` picks one for a URL. Every
transport hands its frames to `Link._take`, so CRC checks, the signing verdict
(etgoa_msgs.mavlink.signing: verified before any state changes) and the tlog hook are the same
on all of them; every transport yields `Received` records (etgoa_msgs.mavlink.received), the
message beside the link's verdict on it, and writes nothing onto the pymavlink message.

UDP: each datagram is framed on its own (a MAVLink frame never spans UDP datagrams), so a
truncated or garbled frame is dropped with its datagram and cannot swallow the start of the
next one. The link answers the address the last authentic datagram came from, as PX4 does;
garbage never moves the peer, and on a signed link only a frame whose signature verified does.
A listening port is bound exclusively (no SO_REUSEADDR): a second program on the same port
is refused with `LinkOpenError` instead of silently taking the link's traffic.
"""
from __future__ import annotations

import errno
import re
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from etgoa_msgs.mavlink import etgoa as dialect
from etgoa_msgs.mavlink.frame_decode import FrameDecoder
from etgoa_msgs.mavlink.received import Received
from etgoa_msgs.mavlink.signing import REJECTED, SIGNED

V1_MAGIC, V2_MAGIC = 0xFE, 0xFD
V1_OVERHEAD = 8  # header 6 + crc 2
V2_OVERHEAD = 12  # header 10 + crc 2
SIGNATURE_LEN = 13
MAX_DATAGRAM = 65535
DEFAULT_BAUD = 57600  # MAVProxy's default, and the usual telemetry-radio rate

MODES = ("udpin", "udpout", "tcp", "tcpin", "serial")
SCHEMES = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpout": "tcp",
           "tcpin": "tcpin", "serial": "serial"}
URL_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, /dev/ttyX,BAUD "
             "or MAVSDK's udp://, udpout://, tcp://, serial:///dev/ttyX:BAUD")


class LinkOpenError(OSError):
    """A link could not be opened (port in use, no such device): one line naming the link."""


@dataclass(frozen=True)
class Endpoint:
    mode: str  # one of MODES
    host: str  # the host, or the device path of a serial link
    port: int  # the port, or the baud rate of a serial link

    def __str__(self) -> str:
        if self.mode == "serial":
            return f"{self.host},{self.port}"
        return f"{self.mode}:{self.host}:{self.port}"

    @property
    def listens(self) -> bool:
        return self.mode in ("udpin", "tcpin")


def _serial(url: str, dev: str, baud: str | None) -> Endpoint:
    if not dev:
        raise ValueError(f"no device in serial link URL {url!r}")
    try:
        rate = DEFAULT_BAUD if baud in (None, "") else int(baud)
    except ValueError:
        raise ValueError(f"bad baud rate in link URL {url!r}") from None
    if not 50 <= rate <= 20_000_000:
        raise ValueError(f"baud rate out of range in link URL {url!r}")
    return Endpoint("serial", dev, rate)


def parse_url(url: str) -> Endpoint:
    """An Endpoint from any spelling in the module docstring; ValueError naming the URL otherwise."""
    text = url.strip()
    if text.lower().startswith("serial:"):
        rest = text[len("serial:"):].removeprefix("//")
        dev, sep, baud = rest.rpartition("," if "," in rest else ":")
        return _serial(url, dev if sep else rest, baud if sep else None)
    if text.startswith("/") or re.fullmatch(r"COM\d+(,\d*)?", text, re.IGNORECASE):
        dev, _, baud = text.partition(",")  # pymavlink's DEVICE,BAUD
        return _serial(url, dev, baud)
    if "://" in text:
        scheme, rest = text.split("://", 1)
    else:
        scheme, _, rest = text.partition(":")
        if scheme.lower() not in SCHEMES:
            scheme, rest = "udpin", text  # a bare HOST:PORT listens, as in pymavlink
    mode = SCHEMES.get(scheme.lower())
    host, sep, port_text = rest.rpartition(":")
    if mode in (None, "serial") or not sep or ":" in host:
        raise ValueError(f"link URL must be {URL_FORMS}; got {url!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"bad port in link URL {url!r}") from None
    if not 0 < port < 65536:
        raise ValueError(f"port out of range in link URL {url!r}")
    if not host:
        host = "0.0.0.0" if mode in ("udpin", "tcpin") else "127.0.0.1"
    return Endpoint(mode, host, port)


def find_frame(data: bytes, pos: int = 0) -> tuple[int, int] | None:
    """(start, size) of the first plausible MAVLink frame at or after `pos`, or None.

    Only lengths are checked here; CRC and signature are the decoder's business. A frame
    that fails to decode makes the caller resume one byte later (see UdpLink.decode_datagram).
    """
    i, n = pos, len(data)
    while i < n:
        b = data[i]
        if b == V2_MAGIC and i + 3 <= n:
            size = V2_OVERHEAD + data[i + 1] + (SIGNATURE_LEN if data[i + 2] & 0x01 else 0)
        elif b == V1_MAGIC and i + 2 <= n:
            size = V1_OVERHEAD + data[i + 1]
        else:
            i += 1
            continue
        if i + size <= n:
            return i, size
        i += 1  # truncated, or a magic byte inside junk: look further
    return None


@dataclass
class LinkStats:
    rx_datagrams: int = 0  # datagrams, or reads on a stream link
    rx_messages: int = 0
    rx_bad: int = 0  # frames failing CRC/length checks, and junk bytes runs
    rx_unknown: int = 0  # well-formed frames of message ids this dialect does not know
    rx_rejected: int = 0  # refused by signing (unsigned or badly signed, not allow-listed)
    tx_messages: int = 0
    tx_errors: int = 0
    connects: int = 0  # stream links: connections made (accepted or established)
    silent_drops: int = 0  # TCP server: clients hung up on for sending no accepted frame in time


@dataclass(eq=False)  # links are compared and hashed by identity (routing tables, peers)
class Link:
    """What every transport shares: its own sequence numbers and signing link id (the signing state is shared)."""

    name: str
    endpoint: Endpoint
    sysid: int
    compid: int = 1
    on_frame: Callable[[str, bytes], None] | None = None  # ("in"|"out", raw frame): the tlog
    stats: LinkStats = field(default_factory=LinkStats)

    def __post_init__(self):
        # Separate decoder and encoder: the decoder's signing state verifies what peers send,
        # the encoder's signs what we send with this link's link_id and its own sequence.
        self.decoder = dialect.MAVLink(None, self.sysid, self.compid)
        self.encoder = dialect.MAVLink(None, self.sysid, self.compid)
        # what receives: pymavlink's decode with its per-id answers kept (frame_decode.py), ~3x faster
        self.frames = FrameDecoder()
        self.signing = None  # a signing.SigningState, set by signing.enable
        self.peer = None  # where send() goes; None = nobody to send to yet
        self.open()

    def open(self) -> None:
        raise NotImplementedError

    def fileno(self) -> int:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    @property
    def connected(self) -> bool:
        """True when receive() needs no upkeep beyond a readable fileno (UDP: always)."""
        return True

    def receive(self, budget: int = 256, stop_after: frozenset[str] = frozenset()) -> list[Received]:
        """Up to `budget` datagrams (stream links: reads) in arrival order, fewer when one of them
        held a message of a type in `stop_after` (the rest wait in the socket for the next call)."""
        raise NotImplementedError

    def ready_to_send(self) -> bool:
        return self.peer is not None

    def send_frame(self, buf: bytes) -> None:
        raise NotImplementedError

    def valid(self, frame: bytearray) -> bool:
        """The frame passes framing and CRC and its id is known; no counters, no tlog, no signing state."""
        try:
            return not isinstance(self.frames.decode(frame), dialect.MAVLink_unknown)
        except Exception:  # noqa: BLE001 - whatever pymavlink raises on junk means no
            return False

    def _take(self, frame: bytearray, arrived: float) -> Received | bool | None:
        """One candidate frame -> its Received, False (a real frame, refused by signing) or None (not a frame)."""
        try:
            m = self.frames.decode(frame)  # framing and CRC only: signatures are checked below
        except Exception:  # noqa: BLE001 - MAVError, and anything pymavlink raises on hostile input
            self.stats.rx_bad += 1
            return None
        if isinstance(m, dialect.MAVLink_unknown):
            # An id we have no CRC_EXTRA for cannot be checked, so it may well be junk that
            # merely starts with a magic byte: count it and let the caller rescan from the
            # next byte, so that it cannot swallow a real frame behind it.
            self.stats.rx_unknown += 1
            return None
        if self.on_frame:
            self.on_frame("in", bytes(frame))
        if self.signing is None:
            self.stats.rx_messages += 1
            return Received(m, authentic=True, arrived=arrived)  # unsigned traffic accepted by policy
        verdict = self.signing.admit(frame)
        if verdict == REJECTED:
            self.stats.rx_rejected += 1
            return False
        self.stats.rx_messages += 1
        if verdict != SIGNED:
            return Received(m, authentic=False, arrived=arrived)  # allowed unsigned: proves nothing
        return Received(m, authentic=True, signed=True, link_id=frame[-13], arrived=arrived)

    def send(self, msg) -> None:
        """Pack `msg` with this link's sequence (and signature) and send it to the peer."""
        if not self.ready_to_send():
            return  # nobody to send to yet: no sequence number spent
        if self.signing is not None:
            # wall-clock time, never backwards, shared by all links (MAVLink signing spec)
            self.encoder.signing.timestamp = self.signing.next_timestamp()
        buf = msg.pack(self.encoder)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self.send_frame(buf)


class UdpLink(Link):
    """One UDP socket: `udpout` sends to a listening client, `udpin` listens for one."""

    def open(self) -> None:
        ep = self.endpoint
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            if ep.mode == "udpin":
                self.sock.bind((ep.host, ep.port))  # exclusive: no SO_REUSEADDR, see the module docstring
            else:
                self.sock.bind((ep.host if ep.host.startswith("127.") else "0.0.0.0", 0))
                self.peer = (ep.host, ep.port)
        except OSError as e:
            self.sock.close()
            raise LinkOpenError(bind_error(ep, e)) from None
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    def receive(self, budget: int = 256, stop_after: frozenset[str] = frozenset()) -> list[Received]:
        """Drain up to `budget` datagrams (see Link.receive); return their frames' records, in arrival order."""
        out = []
        for _ in range(budget):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:  # ICMP port-unreachable from an earlier send, etc.
                if e.errno in (errno.ECONNREFUSED, errno.ECONNRESET, errno.EHOSTUNREACH):
                    continue
                break
            self.stats.rx_datagrams += 1
            got = self.decode_datagram(data, time.perf_counter())
            if any(r.authentic for r in got):  # an unsigned RADIO_STATUS steers nothing
                self.peer = addr
            out.extend(got)
            if stop_after and any(r.msg.get_type() in stop_after for r in got):
                break
        return out

    def decode_datagram(self, data: bytes, arrived: float | None = None) -> list[Received]:
        """The records of the frames in one datagram; `arrived` is when it was read (now if not given)."""
        if arrived is None:
            arrived = time.perf_counter()
        out = []
        pos = 0
        while pos < len(data):
            found = find_frame(data, pos)
            if found is None:
                break
            start, size = found
            r = self._take(bytearray(data[start:start + size]), arrived)
            if r is None:
                pos = start + 1  # a false magic byte: resync on the next one
                continue
            pos = start + size
            if r is not False:
                out.append(r)
        return out

    def send_frame(self, buf: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(buf, self.peer)
        except OSError:
            self.stats.tx_errors += 1  # nobody listening yet, buffer full: telemetry is lossy by design
            return
        self.stats.tx_messages += 1
        if self.on_frame:
            self.on_frame("out", bytes(buf))


def bind_error(ep: Endpoint, e: OSError) -> str:
    if e.errno == errno.EADDRINUSE:
        return f"{ep}: port {ep.port} is already in use (another program is bound there)"
    return f"{ep}: cannot bind {ep.host}:{ep.port}: {e.strerror or e}"
