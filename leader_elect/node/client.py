"""Control client: one request to a member's endpoint, with a timeout (docs/PROTOCOL.md); a ``Session`` keeps
its connection for many.

Without keys a request speaks ZMTP itself over one TCP connection (node/zmtp.py), so that a command run
as a process does not load pyzmq; with keys (CurveZMQ) it goes through a pyzmq DEALER.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

from ..core.wire import (
    DEFAULT_ELECTION,
    LeaderRequest,
    Message,
    ProtocolError,
    Reply,
    StatusRequest,
    WatchRequest,
    decode_reply,
    json_frames,
)
from .zmtp import Connection, ZmtpError

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:  # the keys module (zmq.auth, datetime) only for a keyed request, which loads it itself
    import zmq

    from .keys import ClientKeys


DEFAULT_TIMEOUT_S = 2.0
WATCH_RENEW_S = 3.0


class Unreachable(RuntimeError):
    """No valid reply from the member within the timeout."""


class _Link:
    """One connection to a member: ``send`` frames, ``receive(deadline)`` the next message's frames or
    TimeoutError (OSError if the connection broke)."""

    def __init__(self, endpoint: str, keys: ClientKeys | None, deadline: float) -> None:
        if keys is None:
            connection = Connection(endpoint, deadline)
            self.send: Callable[[list[bytes]], None] = connection.send
            self.receive: Callable[[float], list[bytes]] = connection.receive
            self.close: Callable[[], None] = connection.close
            self.still_open: Callable[[], bool] = connection.still_open
            return
        socket = _curve_socket(endpoint, keys)
        self.send = socket.send_multipart
        self.close = socket.close
        self.still_open = lambda: True  # libzmq answers the PINGs, and redials a closed connection itself

        def receive(deadline: float) -> list[bytes]:
            remaining_ms = (deadline - time.monotonic()) * 1000.0
            if remaining_ms <= 0 or not socket.poll(remaining_ms):
                raise TimeoutError
            return socket.recv_multipart()

        self.receive = receive


class _Closed:
    """A link that is gone, until the next dial: every use is a broken connection."""

    def send(self, frames: list[bytes]) -> None:
        raise ConnectionResetError

    def still_open(self) -> bool:
        return False

    def receive(self, deadline: float) -> list[bytes]:
        raise ConnectionResetError

    def close(self) -> None:
        pass


_CLOSED: _Link = _Closed()  # type: ignore[assignment]


def _curve_socket(endpoint: str, keys: ClientKeys) -> zmq.Socket:
    import zmq

    socket = zmq.Context.instance().socket(zmq.DEALER)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.CURVE_SECRETKEY, keys.secret)
    socket.setsockopt(zmq.CURVE_PUBLICKEY, keys.public)
    socket.setsockopt(zmq.CURVE_SERVERKEY, keys.server)
    socket.connect(endpoint)
    return socket


def _unreachable(endpoint: str, timeout_s: float, keys: ClientKeys | None, why: str = "") -> Unreachable:
    hint = "is a member running there, and is our key on its allowlist?" if keys else "is a member running there?"
    return Unreachable(f"no reply from {endpoint} within {timeout_s:g} s ({why or hint})")


def _receive(link: _Link, deadline: float) -> Reply:
    """The next reply; frames that are not one are passed over."""
    while True:
        try:
            return decode_reply(link.receive(deadline))
        except ProtocolError:
            continue


def _broken(endpoint: str, timeout_s: float, keys: ClientKeys | None, error: OSError) -> Unreachable:
    """A connection that could not be made or broke: said as it is when it is not a plain absence."""
    if isinstance(error, ZmtpError):
        return Unreachable(str(error))
    if isinstance(error, (ConnectionRefusedError, ConnectionResetError)):
        return _unreachable(endpoint, timeout_s, keys)
    return _unreachable(endpoint, timeout_s, keys, str(error))


class Session:
    """Requests to one member over one connection kept open, for a monitor (or a benchmark) that asks often:
    a new connection per request costs a TCP and a ZMTP handshake on both sides, and wakes a resting member.
    It is dialled at the first request, and again after it broke, after the member closed it (an idle
    connection answers no heartbeat PING, so the member hangs up on it after its heartbeat timeout: found
    before the next request is sent), or after a reply did not come in time (a late reply must not answer the
    next request). A request on it is answered at the member's next round (up to a rest later while the
    member rests, docs/OPERATIONS.md "Rest"), where one on a new connection is answered at once. One request
    at a time: not for several threads at once."""

    def __init__(self, endpoint: str, keys: ClientKeys | None = None) -> None:
        self.endpoint = endpoint
        self.keys = keys
        self._link: _Link | None = None

    def request(self, message: Message, timeout_s: float = DEFAULT_TIMEOUT_S) -> Reply:
        """Send one control request and wait for its reply; Unreachable after ``timeout_s``.

        With ``keys`` the connection is CurveZMQ; a member that refuses our key never answers,
        which looks the same as no member at all (the member counts and logs the refusal).
        """
        deadline = time.monotonic() + timeout_s
        if self._link is not None and not self._link.still_open():
            self.close()  # the member hung up on it while it was idle (its heartbeat timeout): dial again
        try:
            if self._link is None:
                self._link = _Link(self.endpoint, self.keys, deadline)
            self._link.send(json_frames(message))
            return _receive(self._link, deadline)
        except TimeoutError:
            self.close()
            raise _unreachable(self.endpoint, timeout_s, self.keys) from None
        except OSError as error:
            self.close()
            raise _broken(self.endpoint, timeout_s, self.keys, error) from None

    def close(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None


def request(endpoint: str, message: Message, timeout_s: float = DEFAULT_TIMEOUT_S,
            keys: ClientKeys | None = None) -> Reply:
    """One control request on a connection of its own (``Session.request``), closed after it."""
    session = Session(endpoint, keys)
    try:
        return session.request(message, timeout_s)
    finally:
        session.close()


def leader(endpoint: str, timeout_s: float = DEFAULT_TIMEOUT_S, keys: ClientKeys | None = None,
           election: str = DEFAULT_ELECTION) -> dict:
    return request(endpoint, LeaderRequest(election), timeout_s, keys).data


def status(endpoint: str, timeout_s: float = DEFAULT_TIMEOUT_S, keys: ClientKeys | None = None) -> dict:
    """The member's STATUS? reply: the leader fields, neighbours, parameters, counters (docs/PROTOCOL.md)."""
    return request(endpoint, StatusRequest(), timeout_s, keys).data


def watch(endpoint: str, timeout_s: float = DEFAULT_TIMEOUT_S, keys: ClientKeys | None = None,
          election: str = DEFAULT_ELECTION) -> Iterator[Reply]:
    """Yield the subscription reply, then every leader change of ``election``, renewing the lease as we go."""
    try:
        link = _Link(endpoint, keys, time.monotonic() + timeout_s)
    except TimeoutError:
        raise _unreachable(endpoint, timeout_s, keys) from None
    except OSError as error:
        raise _broken(endpoint, timeout_s, keys, error) from None
    try:
        try:
            link.send(json_frames(WatchRequest(election)))
            first = _receive(link, time.monotonic() + timeout_s)
        except TimeoutError:
            raise _unreachable(endpoint, timeout_s, keys) from None
        except OSError as error:
            raise _broken(endpoint, timeout_s, keys, error) from None
        yield first
        renew_at = time.monotonic() + WATCH_RENEW_S
        last_heard = time.monotonic()
        while True:
            try:
                reply = _receive(link, min(renew_at, time.monotonic() + 0.5))
                last_heard = time.monotonic()
                if reply.kind in ("leader-changed", "leader-value"):  # a new leader, or its advertised value
                    yield reply
            except TimeoutError:
                pass
            except OSError:  # the member went (a restart, say): dial again, as a DEALER would, and subscribe
                link.close()
                time.sleep(0.1)
                try:
                    link = _Link(endpoint, keys, time.monotonic() + 0.5)
                    renew_at = time.monotonic()
                except OSError:  # TimeoutError too: not back yet
                    link = _CLOSED
            if time.monotonic() >= renew_at:
                try:
                    link.send(json_frames(WatchRequest(election)))
                except OSError:
                    pass  # seen as the next receive fails
                renew_at = time.monotonic() + WATCH_RENEW_S
            if time.monotonic() - last_heard > 3 * WATCH_RENEW_S + timeout_s:
                raise Unreachable(f"{endpoint} stopped answering")
    finally:
        link.close()
