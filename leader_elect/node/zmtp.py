"""A ZeroMQ DEALER's side of one connection, in plain sockets: what a control command needs, without libzmq.

Loading pyzmq is about 70 ms, a third of a control command run as a process, for one request and its
reply on one connection. A member's ROUTER speaks ZMTP 3 (RFC 23 and 37, the NULL mechanism when it
runs without keys), which is small enough to speak here: the 64-byte greeting, a READY command each way
naming the socket types, then frames (a flags byte: MORE 1, LONG 2, COMMAND 4; a length of one byte or,
LONG, eight; the body). The member's heartbeat PINGs are answered with PONGs, so a ``watch`` lasts.
A keyed request (CurveZMQ) still goes through pyzmq (node/client.py).
"""

from __future__ import annotations

import _socket  # socket.py's wrapper is not needed for one connection, and its enum set-up is 4 ms of a command
import struct
import time

from ..core.wire import MAX_REPLY_BODY_BYTES
from .endpoints import host_port

#: Signature (0xFF, the 8-byte length of a ZMTP 1.0 peer's first frame, 1 as libzmq sends it, 0x7F),
#: version 3.0, mechanism NULL (20 bytes), as-server 0, filler.
GREETING = b"\xff" + bytes(7) + b"\x01\x7f" + b"\x03\x00" + b"NULL".ljust(20, b"\x00") + b"\x00" + bytes(31)
MORE, LONG, COMMAND = 1, 2, 4
#: How often a refused connection is tried again until the caller's deadline (a DEALER's reconnect interval).
RECONNECT_S = 0.1
#: A frame larger than the largest reply is not one of ours: the connection is given up.
MAX_FRAME_BYTES = MAX_REPLY_BODY_BYTES


class ZmtpError(OSError):
    """The other side is not a ZMTP 3 peer we can talk to (or said ERROR)."""


def _command(name: bytes, data: bytes) -> bytes:
    body = bytes([len(name)]) + name + data
    return _frame(body, COMMAND)


def _frame(body: bytes, flags: int) -> bytes:
    if len(body) > 255:
        return bytes([flags | LONG]) + struct.pack(">Q", len(body)) + body
    return bytes([flags, len(body)]) + body


def _property(name: bytes, value: bytes) -> bytes:
    return bytes([len(name)]) + name + struct.pack(">I", len(value)) + value


READY = _command(b"READY", _property(b"Socket-Type", b"DEALER") + _property(b"Identity", b""))


def _connect(address: tuple[bytes | str, int], timeout: float) -> _socket.socket:
    """``socket.create_connection``: each address the host has, in turn, until one takes the connection;
    else the first one's error."""
    errors: list[OSError] = []
    for family, kind, protocol, _, where in _socket.getaddrinfo(*address, 0, _socket.SOCK_STREAM):
        connection = _socket.socket(family, kind, protocol)
        try:
            connection.settimeout(timeout)
            connection.connect(where)
            return connection
        except OSError as failed:
            connection.close()
            errors.append(failed)
    raise errors[0] if errors else OSError(f"getaddrinfo found no address of {address[0]!r}")


class Connection:
    """One connection to a ZMTP ROUTER at ``endpoint`` (checked: endpoints.check_endpoint), made by
    ``deadline`` (time.monotonic) or TimeoutError; a refused connection is tried again every RECONNECT_S
    until then, as a DEALER reconnects."""

    def __init__(self, endpoint: str, deadline: float) -> None:
        host, port = host_port(endpoint)
        # An ASCII host as bytes: a str is encoded with the IDNA codec, whose import is 3 ms of a command.
        address = (host.encode() if host.isascii() else host, port)
        self._buffer = bytearray()
        self._frames: list[bytes] = []  # of a message not yet whole (a deadline may fall between its frames)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError
            try:
                self._socket = _connect(address, remaining)
                break
            except (ConnectionRefusedError, ConnectionResetError):  # not up yet: as a DEALER, try again
                time.sleep(min(RECONNECT_S, max(0.0, deadline - time.monotonic())))
        try:
            self._socket.setsockopt(_socket.IPPROTO_TCP, _socket.TCP_NODELAY, 1)
            self._socket.sendall(GREETING + READY)
            greeting = self._read(64, deadline)
            if greeting[0] != 0xFF or greeting[9] != 0x7F or greeting[10] < 3:
                raise ZmtpError(f"{endpoint}: not a ZMTP 3 peer")
            if greeting[12:32].rstrip(b"\x00") != b"NULL":
                mechanism = greeting[12:32].rstrip(b"\x00").decode(errors="replace")
                raise ZmtpError(f"{endpoint}: the member asks for {mechanism} (give --keys)")
            flags, body = self._read_frame(deadline)
            if not flags & COMMAND or not body.startswith(b"\x05READY"):
                raise ZmtpError(f"{endpoint}: no READY ({_name(body)})")
        except ConnectionResetError:  # libzmq hangs up on a mechanism it was not set up for
            self._socket.close()
            raise ZmtpError(f"{endpoint}: the member hung up in the handshake (one run with --keys asks for them)") \
                from None
        except BaseException:
            self._socket.close()
            raise

    def send(self, frames: list[bytes]) -> None:
        last = len(frames) - 1
        self._socket.sendall(b"".join(_frame(bytes(f), MORE if i < last else 0) for i, f in enumerate(frames)))

    def receive(self, deadline: float) -> list[bytes]:
        """The next whole message, or TimeoutError at ``deadline``; PINGs are answered meanwhile."""
        frames = self._frames
        while True:
            flags, body = self._read_frame(deadline)
            if flags & COMMAND:
                name = _name(body)
                if name == "PING":
                    self._pong(body)
                elif name == "ERROR":
                    raise ZmtpError(body[7:].decode(errors="replace"))
                continue
            frames.append(body)
            if not flags & MORE:
                self._frames = []
                return frames

    def still_open(self) -> bool:
        """Between requests, without waiting: False if the member closed the connection or it broke. Nothing
        answers the member's heartbeat PINGs while the connection is idle, so the member hangs up on it after
        its heartbeat timeout; the PINGs that came before that are answered here, and anything else that came
        is left for ``receive``."""
        try:
            self._socket.setblocking(False)
            try:
                while chunk := self._socket.recv(65536):
                    self._buffer += chunk
                return False  # the member closed it
            except BlockingIOError:
                pass
            finally:
                self._socket.setblocking(True)
            while (whole := self._whole_frame()) is not None and whole[0] & COMMAND:
                _, body = self._read_frame(time.monotonic() + 1.0)  # whole in the buffer: no wait
                if _name(body) == "PING":
                    self._pong(body)
            return True
        except OSError:
            return False

    def close(self) -> None:
        self._socket.close()

    def _pong(self, ping: bytes) -> None:
        """The PONG to a PING command: after its TTL (2 bytes), up to 16 bytes of context, which it returns."""
        self._socket.sendall(_command(b"PONG", ping[1 + 4 + 2:]))

    # --- bytes in -------------------------------------------------------------------------

    def _whole_frame(self) -> tuple[int, int, int] | None:
        """(flags, head, size) of the frame at the buffer's start if it is whole there, else None."""
        buffer = self._buffer
        if len(buffer) < 2:
            return None
        flags = buffer[0]
        head = 9 if flags & LONG else 2
        if len(buffer) < head:
            return None
        size = struct.unpack_from(">Q", buffer, 1)[0] if flags & LONG else buffer[1]
        return (flags, head, size) if len(buffer) >= head + size else None

    def _read_frame(self, deadline: float) -> tuple[int, bytes]:
        """The next frame, taken from the buffer only once it is whole: a deadline that falls in the middle
        of one leaves it to the next call."""
        self._fill(2, deadline)  # the flags and a short frame's size (or a long one's first size byte)
        flags = self._buffer[0]
        head = 9 if flags & LONG else 2
        self._fill(head, deadline)
        size = struct.unpack_from(">Q", self._buffer, 1)[0] if flags & LONG else self._buffer[1]
        if size > MAX_FRAME_BYTES:
            raise ZmtpError(f"a frame of {size} bytes")
        self._fill(head + size, deadline)
        body = bytes(self._buffer[head:head + size])
        del self._buffer[:head + size]
        return flags, body

    def _read(self, count: int, deadline: float) -> bytes:
        self._fill(count, deadline)
        data = bytes(self._buffer[:count])
        del self._buffer[:count]
        return data

    def _fill(self, count: int, deadline: float) -> None:
        """At least ``count`` bytes in the buffer, or TimeoutError at ``deadline``."""
        while len(self._buffer) < count:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError
            self._socket.settimeout(remaining)  # socket.timeout is TimeoutError
            chunk = self._socket.recv(65536)
            if not chunk:
                raise ConnectionResetError("the member closed the connection")
            self._buffer += chunk


def _name(command: bytes) -> str:
    return command[1:1 + command[0]].decode(errors="replace") if command else ""
