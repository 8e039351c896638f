"""Stream links (TCP client, TCP server, serial port): a byte stream framed into MAVLink frames.

Unlike a datagram, a stream may cut a frame anywhere, so `StreamFramer` keeps the bytes of
an incomplete frame until the rest arrives and resyncs one byte on after a frame that fails
its CRC. A false magic byte claiming a long frame would hold every real frame behind it
until that many bytes came (a stalled lockstep): while a frame is incomplete, a complete
frame that passes its CRC further on shows the first was junk. Every frame then goes
through `Link._take` (CRC, signing verdict, tlog) and comes out as a `Received`, as on UDP;
its arrival is the read that completed it.

Writes never block the loop: bytes go to an out-buffer flushed as the transport accepts
them; when OUT_MAX bytes are already waiting (a peer that stopped reading) whole frames are
dropped and counted in tx_errors, so telemetry stays lossy by design and never half-sent.

Transports: serial ports use pymavlink's `mavserial` (pyserial, with its workaround for the
kernels that miss a baud change). TCP uses plain non-blocking sockets because pymavlink's
`mavtcp` blocks in connect() for its retries (printing on stdout, where our ready line goes)
and its `mavtcpin` never notices a client's EOF (a closed socket then reads as ready forever).
The TCP client reconnects every RETRY_S while the server is away; the TCP server takes one
client at a time (the next waits in the listen backlog until the first hangs up), so a second
program cannot silently take the link, as ArduPilot's SITL serves its TCP ports. A client that
sends no frame the link accepts within HELLO_S of being accepted is hung up on: every MAVLink
peer sends HEARTBEAT at 1 Hz, and a silent socket (or one speaking junk, or unsigned frames to a
signed link) must not hold the one slot while the real vehicle waits in the backlog behind it.
"""
from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import time

from etgoa_msgs.mavlink.links import (
    SIGNATURE_LEN,
    V1_MAGIC,
    V1_OVERHEAD,
    V2_MAGIC,
    V2_OVERHEAD,
    Link,
    LinkOpenError,
    bind_error,
)
from etgoa_msgs.mavlink.received import Received

OUT_MAX = 256 * 1024  # bytes waiting for a slow peer before frames are dropped
READ_CHUNK = 65536
RETRY_S = 0.5  # TCP client reconnect / serial reopen period
HELLO_S = 3.0  # a TCP server's client must send an accepted frame this soon: three heartbeats


class StreamFramer:
    """Bytes in, candidate frames to `take` out; an incomplete frame waits for its remaining bytes."""

    def __init__(self, take, valid):
        self.take = take  # Link._take(frame, arrived): Received, False (refused) or None (not a frame)
        self.valid = valid  # frame -> passes CRC, with no side effects (Link.valid)
        self.buf = bytearray()

    @staticmethod
    def _size(buf, pos: int, n: int) -> int | None:
        """The frame length the header at `pos` claims, None while its length bytes are missing."""
        if buf[pos] == V2_MAGIC:
            return V2_OVERHEAD + buf[pos + 1] + (SIGNATURE_LEN if buf[pos + 2] & 0x01 else 0) if pos + 3 <= n else None
        return V1_OVERHEAD + buf[pos + 1] if pos + 2 <= n else None

    def _next_magic(self, pos: int) -> int:
        starts = [i for i in (self.buf.find(V2_MAGIC, pos), self.buf.find(V1_MAGIC, pos)) if i >= 0]
        return min(starts) if starts else -1

    def _later_frame(self, pos: int, n: int) -> int | None:
        """The start of a complete, CRC-valid frame after `pos` (proof that the frame at pos is junk)."""
        q = self._next_magic(pos + 1)
        while 0 <= q < n:
            size = self._size(self.buf, q, n)
            if size is not None and q + size <= n and self.valid(bytearray(self.buf[q:q + size])):
                return q
            q = self._next_magic(q + 1)
        return None

    def feed(self, data: bytes, arrived: float) -> list[Received]:
        """The records of the frames `data` completes; `arrived` is when it was read."""
        buf = self.buf
        buf += data
        out, pos, n = [], 0, len(buf)
        while pos < n:
            pos = self._next_magic(pos)
            if pos < 0:
                pos = n  # junk without a magic byte
                break
            size = self._size(buf, pos, n)
            if size is None or pos + size > n:
                later = self._later_frame(pos, n)
                if later is None:
                    break  # the rest of this frame has not arrived yet
                pos = later  # it was a false magic byte: a real frame follows
                continue
            r = self.take(bytearray(buf[pos:pos + size]), arrived)
            if r is None:
                pos += 1  # a false magic byte: resync on the next one
                continue
            pos += size
            if r is not False:
                out.append(r)
        del buf[:pos]
        return out

    def reset(self) -> None:
        self.buf.clear()


class _Placeholder:
    """A never-readable descriptor for select() while a stream link has no transport open."""

    def __init__(self):
        self.a, self.b = socket.socketpair()

    def fileno(self) -> int:
        return self.a.fileno()

    def close(self) -> None:
        self.a.close()
        self.b.close()


class StreamLink(Link):
    """The framing, out-buffer and upkeep shared by TCP and serial; subclasses open, read and write."""

    def open(self) -> None:
        self.framer = StreamFramer(self._take, self.valid)
        self.out = bytearray()
        self.idle = _Placeholder()
        self._retry_at = 0.0
        self._open()

    # transport hooks
    def _open(self) -> None: ...
    def _upkeep(self) -> None: ...  # (re)connect or accept, when due
    def _fd(self) -> int | None: ...  # the transport's descriptor, None while there is none
    def _read(self) -> bytes: ...  # b"" when nothing is there; raises OSError when the peer went away
    def _write(self, data: bytes) -> int: ...  # bytes taken
    def _drop(self) -> None: ...  # close the transport (the peer hung up or failed)

    @property
    def connected(self) -> bool:
        return self.peer is not None

    def fileno(self) -> int:
        fd = self._fd()
        return self.idle.fileno() if fd is None else fd

    def _lost(self) -> None:
        self._drop()
        self.peer = None
        self.framer.reset()
        self.out.clear()
        self._retry_at = time.monotonic() + RETRY_S

    def receive(self, budget: int = 256, stop_after: frozenset[str] = frozenset()) -> list[Received]:
        self._upkeep()
        if not self.connected:
            return []
        out = []
        for _ in range(budget):
            try:
                data = self._read()
            except OSError:
                self._lost()
                break
            if not data:
                break
            self.stats.rx_datagrams += 1
            got = self.framer.feed(data, time.perf_counter())
            out.extend(got)
            if stop_after and any(r.msg.get_type() in stop_after for r in got):
                break
        self._flush()
        return out

    def ready_to_send(self) -> bool:
        self._upkeep()
        if not self.connected:
            self.stats.tx_errors += 1
            return False
        return True

    def send_frame(self, buf: bytes) -> None:
        if not self.ready_to_send():
            return
        if len(self.out) + len(buf) > OUT_MAX:
            self.stats.tx_errors += 1  # the peer stopped reading: drop whole frames, never half of one
            self._flush()
            return
        self.out += buf
        self.stats.tx_messages += 1
        if self.on_frame:
            self.on_frame("out", bytes(buf))
        self._flush()

    def _flush(self) -> None:
        if not self.out or not self.connected:
            return
        try:
            n = self._write(bytes(self.out))
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._lost()
            return
        del self.out[:n or 0]

    def close(self) -> None:
        if self.connected:
            self._flush()
        self._drop()
        self.peer = None
        self.idle.close()


class _TcpStream(StreamLink):
    sock: socket.socket | None = None

    def _fd(self):
        return None if self.sock is None else self.sock.fileno()

    def _read(self) -> bytes:
        try:
            data = self.sock.recv(READ_CHUNK)
        except (BlockingIOError, InterruptedError):
            return b""
        if not data:
            raise ConnectionResetError("peer closed the connection")
        return data

    def _write(self, data: bytes) -> int:
        return self.sock.send(data)

    def _drop(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpClientLink(_TcpStream):
    """`tcp:H:P`: connect to a TCP server, and reconnect every RETRY_S while it is away."""

    def _open(self) -> None:
        self.connecting = False
        self._upkeep()

    def _upkeep(self) -> None:
        if self.sock is None:
            now = time.monotonic()
            if now < self._retry_at:
                return
            self._retry_at = now + RETRY_S
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # a heartbeat must not wait for company
            try:
                err = s.connect_ex((self.endpoint.host, self.endpoint.port))
            except OSError as e:  # a host name that does not resolve
                err = e.errno or errno.EHOSTUNREACH
            if err not in (0, errno.EINPROGRESS):
                s.close()
                return
            self.sock, self.connecting = s, True
        if self.connecting:  # a non-blocking connect is done once the socket is writable
            _, w, _ = select.select([], [self.sock], [], 0)
            if not w:
                return
            if self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR):
                self._lost()  # refused: nobody listens yet
                return
            self.connecting = False
            self.peer = self.sock.getpeername()
            self.stats.connects += 1

    def _drop(self) -> None:
        super()._drop()
        self.connecting = False


class TcpServerLink(_TcpStream):
    """`tcpin:H:P`: listen; serve one client at a time, the next one once it hangs up (or HELLO_S passes in silence)."""

    hello_by: float | None = None  # monotonic deadline for the first accepted frame of the client

    def _open(self) -> None:
        ep = self.endpoint
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # SO_REUSEADDR on a TCP listener only allows a restart over TIME_WAIT connections;
        # Linux still refuses a second listener on the port (EADDRINUSE)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((ep.host, ep.port))
            self.listener.listen(4)
        except OSError as e:
            self.listener.close()
            raise LinkOpenError(bind_error(ep, e)) from None
        self.listener.setblocking(False)

    def _fd(self):
        return self.listener.fileno() if self.sock is None else self.sock.fileno()

    def receive(self, budget: int = 256, stop_after: frozenset[str] = frozenset()) -> list[Received]:
        out = super().receive(budget, stop_after)
        if out:
            self.hello_by = None
        return out

    def _upkeep(self) -> None:
        # called by every receive and send: a silent client never makes the socket readable, but
        # the programs serving it send heartbeats and telemetry, so its deadline is still seen
        if self.sock is not None:
            if self.hello_by is None or time.monotonic() < self.hello_by:
                return
            self.stats.silent_drops += 1
            self._lost()  # and take the next client waiting in the backlog now
        try:
            s, addr = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock, self.peer = s, addr
        self.hello_by = time.monotonic() + HELLO_S
        self.stats.connects += 1

    def close(self) -> None:
        super().close()
        self.listener.close()


class SerialLink(StreamLink):
    """`/dev/ttyX,BAUD`: a serial port through pymavlink's mavserial; reopened every RETRY_S if it goes away."""

    port = None

    def _open(self) -> None:
        if not self._reopen():
            raise LinkOpenError(f"{self.endpoint}: cannot open serial port {self.endpoint.host}: {self._why}")

    def _reopen(self) -> bool:
        from pymavlink import mavutil

        try:
            self.port = mavutil.mavserial(self.endpoint.host, baud=self.endpoint.port,
                                          source_system=self.sysid, source_component=self.compid)
        except Exception as e:  # noqa: BLE001 - serial.SerialException, OSError: no such device, busy, no permission
            self._why = str(e).splitlines()[0] if str(e) else type(e).__name__
            self.port = None
            return False
        self.port.port.write_timeout = 0  # non-blocking writes: a slow radio never stalls the loop
        self.peer = self.endpoint.host
        self.stats.connects += 1
        return True

    def _upkeep(self) -> None:
        if self.port is None and time.monotonic() >= self._retry_at:
            self._retry_at = time.monotonic() + RETRY_S
            self._reopen()

    def _fd(self):
        return None if self.port is None else self.port.fd

    def _read(self) -> bytes:
        try:
            return self.port.port.read(READ_CHUNK)
        except Exception as e:  # noqa: BLE001 - pyserial's SerialException on a vanished device
            raise OSError(str(e)) from None

    def _write(self, data: bytes) -> int:
        if self.port.fd is not None:
            # os.write on pyserial's non-blocking descriptor: pyserial's own write with
            # write_timeout 0 spins forever on EAGAIN when the line is full
            return os.write(self.port.fd, data)
        try:  # (no descriptor: Windows) pyserial's write, non-blocking
            return self.port.port.write(data) or 0
        except Exception as e:  # noqa: BLE001 - pyserial's SerialException, as in _read
            raise OSError(str(e)) from None

    def _drop(self) -> None:
        if self.port is not None:
            with contextlib.suppress(Exception):  # a vanished device may fail to close too: it is gone either way
                self.port.close()
            self.port = None
