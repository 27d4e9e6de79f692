"""Control client: one request to a member's endpoint, with a timeout (docs/PROTOCOL.md)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

import zmq

from ..core.protocol import (
    DEFAULT_ELECTION,
    LeaderRequest,
    Message,
    ProtocolError,
    Reply,
    StatusRequest,
    WatchRequest,
    decode,
    encode,
)

if TYPE_CHECKING:  # the keys module (zmq.auth, datetime) only for a keyed request, which loads it itself
    from .keys import ClientKeys

DEFAULT_TIMEOUT_S = 2.0
WATCH_RENEW_S = 3.0


class Unreachable(RuntimeError):
    """No valid reply from the member within the timeout."""


def _socket(context: zmq.Context, endpoint: str, keys: ClientKeys | None = None) -> zmq.Socket:
    socket = context.socket(zmq.DEALER)
    socket.setsockopt(zmq.LINGER, 0)
    if keys is not None:
        socket.setsockopt(zmq.CURVE_SECRETKEY, keys.secret)
        socket.setsockopt(zmq.CURVE_PUBLICKEY, keys.public)
        socket.setsockopt(zmq.CURVE_SERVERKEY, keys.server)
    socket.connect(endpoint)
    return socket


def _unreachable(endpoint: str, timeout_s: float, keys: ClientKeys | None) -> Unreachable:
    hint = "is a member running there, and is our key on its allowlist?" if keys else "is a member running there?"
    return Unreachable(f"no reply from {endpoint} within {timeout_s:g} s ({hint})")


def _receive(socket: zmq.Socket, deadline: float) -> Reply:
    while True:
        remaining_ms = (deadline - time.monotonic()) * 1000.0
        if remaining_ms <= 0 or not socket.poll(remaining_ms):
            raise TimeoutError
        try:
            reply = decode(socket.recv_multipart())
        except ProtocolError:
            continue
        if isinstance(reply, Reply):
            return reply


def request(endpoint: str, message: Message, timeout_s: float = DEFAULT_TIMEOUT_S,
            keys: ClientKeys | None = None) -> Reply:
    """Send one control request and wait for its reply; Unreachable after ``timeout_s``.

    With ``keys`` the connection is CurveZMQ; a member that refuses our key never answers,
    which looks the same as no member at all (the member counts and logs the refusal).
    """
    context = zmq.Context.instance()
    socket = _socket(context, endpoint, keys)
    try:
        socket.send_multipart(encode(message))
        return _receive(socket, time.monotonic() + timeout_s)
    except TimeoutError:
        raise _unreachable(endpoint, timeout_s, keys) from None
    finally:
        socket.close()


def leader(endpoint: str, timeout_s: float = DEFAULT_TIMEOUT_S, keys: ClientKeys | None = None,
           election: str = DEFAULT_ELECTION) -> dict:
    return request(endpoint, LeaderRequest(election), timeout_s, keys).data


def status(endpoint: str, timeout_s: float = DEFAULT_TIMEOUT_S, keys: ClientKeys | None = None) -> dict:
    """The member's STATUS? reply: the leader fields, neighbours, parameters, counters (docs/PROTOCOL.md)."""
    return request(endpoint, StatusRequest(), timeout_s, keys).data


def watch(endpoint: str, timeout_s: float = DEFAULT_TIMEOUT_S, keys: ClientKeys | None = None,
          election: str = DEFAULT_ELECTION) -> Iterator[Reply]:
    """Yield the subscription reply, then every leader change of ``election``, renewing the lease as we go."""
    context = zmq.Context.instance()
    socket = _socket(context, endpoint, keys)
    try:
        socket.send_multipart(encode(WatchRequest(election)))
        try:
            first = _receive(socket, time.monotonic() + timeout_s)
        except TimeoutError:
            raise _unreachable(endpoint, timeout_s, keys) from None
        yield first
        renew_at = time.monotonic() + WATCH_RENEW_S
        last_heard = time.monotonic()
        while True:
            try:
                reply = _receive(socket, min(renew_at, time.monotonic() + 0.5))
                last_heard = time.monotonic()
                if reply.kind in ("leader-changed", "leader-value"):  # a new leader, or its advertised value
                    yield reply
            except TimeoutError:
                pass
            if time.monotonic() >= renew_at:
                socket.send_multipart(encode(WatchRequest(election)))
                renew_at = time.monotonic() + WATCH_RENEW_S
            if time.monotonic() - last_heard > 3 * WATCH_RENEW_S + timeout_s:
                raise Unreachable(f"{endpoint} stopped answering")
    finally:
        socket.close()
