"""UDP links: one socket each, datagrams in -> decoded messages, messages out -> datagrams.

A link knows its socket, its peer and its own MAVLink encoder/decoder pair, nothing about
what the messages mean. URLs follow pymavlink: `udpout:HOST:PORT` sends to a client that
listens there (PX4 SITL's arrangement), `udpin:HOST:PORT` listens for a client. Either way
the link answers the address the last valid MAVLink datagram came from, as PX4 does, so a
client may also talk from another port; garbage never moves the peer, and on a signed link
only a frame whose signature verified does (etgoa.mavlink.signing).

Each datagram is framed on its own (a MAVLink frame never spans UDP datagrams): a
truncated or garbled frame is dropped with its datagram and cannot swallow the start of
the next one, which is what keeps malformed input from stalling the vehicle.
"""
from __future__ import annotations

import errno
import socket
from dataclasses import dataclass, field
from typing import Callable

from etgoa.mavlink import etgoa as dialect
from etgoa.mavlink.signing import REJECTED, SIGNED

V1_MAGIC, V2_MAGIC = 0xFE, 0xFD
V1_OVERHEAD = 8  # header 6 + crc 2
V2_OVERHEAD = 12  # header 10 + crc 2
SIGNATURE_LEN = 13
MAX_DATAGRAM = 65535


@dataclass(frozen=True)
class Endpoint:
    mode: str  # "udpout" (we send to host:port) | "udpin" (we listen on host:port)
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


def parse_url(url: str) -> Endpoint:
    """`udpout:H:P`, `udpin:H:P`, `udp:H:P` (= udpin, as in pymavlink); `udpin://H:P` also accepted."""
    text = url.strip().replace("://", ":")
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udpout", "udpin", "udp"):
        raise ValueError(f"link URL must be udpout:HOST:PORT or udpin:HOST:PORT, got {url!r}")
    mode = "udpin" if parts[0] == "udp" else parts[0]
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"bad port in link URL {url!r}") from None
    if not 0 < port < 65536:
        raise ValueError(f"port out of range in link URL {url!r}")
    return Endpoint(mode, parts[1] or "127.0.0.1", port)


def find_frame(data: bytes, pos: int = 0) -> tuple[int, int] | None:
    """(start, size) of the first plausible MAVLink frame at or after `pos`, or None.

    Only lengths are checked here; CRC and signature are the decoder's business. A frame
    that fails to decode makes the caller resume one byte later (see UdpLink.receive).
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
    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0  # frames failing CRC/length checks, and junk bytes runs
    rx_unknown: int = 0  # well-formed frames of message ids this dialect does not know
    rx_rejected: int = 0  # refused by signing (unsigned or badly signed, not allow-listed)
    tx_messages: int = 0
    tx_errors: int = 0


@dataclass(eq=False)  # links are compared and hashed by identity (routing tables, peers)
class UdpLink:
    """One UDP endpoint with its own sequence numbers and signing link id (the signing state is shared)."""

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
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if self.endpoint.mode == "udpin":
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind((self.endpoint.host, self.endpoint.port))
            self.peer: tuple[str, int] | None = None
        else:
            self.sock.bind((self.endpoint.host if self.endpoint.host.startswith("127.") else "0.0.0.0", 0))
            self.peer = (self.endpoint.host, self.endpoint.port)
        self.sock.setblocking(False)
        self.signing = None  # a signing.SigningState, set by signing.enable

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # -- receiving
    def receive(self, budget: int = 256) -> list:
        """Drain up to `budget` datagrams; return the decoded messages (in arrival order)."""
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
            msgs = self.decode_datagram(data)
            if any(m._etgoa_authentic for m in msgs):  # an unsigned RADIO_STATUS steers nothing
                self.peer = addr
            out.extend(msgs)
        return out

    def decode_datagram(self, data: bytes) -> list:
        msgs = []
        pos = 0
        while pos < len(data):
            found = find_frame(data, pos)
            if found is None:
                break
            start, size = found
            frame = bytearray(data[start:start + size])
            try:
                m = self.decoder.decode(frame)  # framing and CRC only: the decoder holds no key
            except Exception:  # MAVError, and anything pymavlink raises on hostile input
                self.stats.rx_bad += 1
                pos = start + 1  # a false magic byte: resync on the next one
                continue
            if isinstance(m, dialect.MAVLink_unknown):
                # An id we have no CRC_EXTRA for cannot be checked, so it may well be junk that
                # merely starts with a magic byte: count it and rescan from the next byte, so
                # that it cannot swallow a real frame behind it.
                self.stats.rx_unknown += 1
                pos = start + 1
                continue
            pos = start + size
            if self.on_frame:
                self.on_frame("in", bytes(frame))
            m._etgoa_authentic = True
            if self.signing is not None:
                verdict = self.signing.admit(frame)
                if verdict == REJECTED:
                    self.stats.rx_rejected += 1
                    continue
                m._etgoa_authentic = verdict == SIGNED
                m._signed = verdict == SIGNED
                if m._signed:
                    m._link_id = frame[-13]
            self.stats.rx_messages += 1
            msgs.append(m)
        return msgs

    # -- sending
    def send(self, msg) -> None:
        """Pack `msg` with this link's sequence (and signature) and send it to the peer."""
        if self.peer is None:
            return
        if self.signing is not None:
            # wall-clock time, never backwards, shared by all links (MAVLink signing spec)
            self.encoder.signing.timestamp = self.signing.next_timestamp()
        buf = msg.pack(self.encoder)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self.send_frame(buf)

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
