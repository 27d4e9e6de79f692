"""node/zmtp.py against libzmq itself: a pyzmq ROUTER in this process, our plain-socket DEALER side."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

import pytest
import zmq

from leader_elect.node.zmtp import Connection, ZmtpError


@pytest.fixture
def router() -> Iterator[tuple[zmq.Socket, str]]:
    yield from _router()


@pytest.fixture
def pinging_router() -> Iterator[tuple[zmq.Socket, str]]:
    """A ROUTER that pings every 50 ms and drops a connection unanswered for 150 ms (set before it binds:
    a listener's connections take the options it had when it bound)."""
    yield from _router({zmq.HEARTBEAT_IVL: 50, zmq.HEARTBEAT_TIMEOUT: 150})


def _router(options: dict[int, int] | None = None) -> Iterator[tuple[zmq.Socket, str]]:
    context = zmq.Context()
    socket = context.socket(zmq.ROUTER)
    socket.setsockopt(zmq.LINGER, 0)
    for option, value in (options or {}).items():
        socket.setsockopt(option, value)
    port = socket.bind_to_random_port("tcp://127.0.0.1")
    try:
        yield socket, f"tcp://127.0.0.1:{port}"
    finally:
        socket.close()
        context.term()


def echo_once(socket: zmq.Socket, extra: bytes = b"") -> threading.Thread:
    """Answer the next message with its frames reversed, and ``extra`` as one frame more."""
    def run() -> None:
        if socket.poll(5000):
            routing, *frames = socket.recv_multipart()
            socket.send_multipart([routing, *reversed(frames), extra])
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_message_of_short_and_long_frames_goes_and_comes_back_whole(router) -> None:  # noqa: ANN001
    socket, endpoint = router
    thread = echo_once(socket, b"z" * 70_000)
    connection = Connection(endpoint, time.monotonic() + 5)
    try:
        connection.send([b"LE/5", b"", b"x" * 300])
        assert connection.receive(time.monotonic() + 5) == [b"x" * 300, b"", b"LE/5", b"z" * 70_000]
    finally:
        connection.close()
        thread.join(5)


@contextlib.contextmanager
def watched_connection(socket: zmq.Socket, endpoint: str) -> Iterator[tuple[Connection, zmq.Socket]]:
    """Our connection to the ROUTER, and a monitor of the ROUTER's disconnections; both closed after."""
    monitor = socket.get_monitor_socket(zmq.EVENT_DISCONNECTED)
    connection = Connection(endpoint, time.monotonic() + 5)
    try:
        yield connection, monitor
    finally:
        connection.close()
        socket.disable_monitor()
        monitor.close()


def assert_still_answered(socket: zmq.Socket, connection: Connection, monitor: zmq.Socket) -> None:
    """The ROUTER kept the connection, and a request on it gets its reply (no PING passes for it)."""
    assert not monitor.poll(0), "the ROUTER dropped the connection"
    thread = echo_once(socket)
    connection.send([b"still", b"here"])
    assert connection.receive(time.monotonic() + 5) == [b"here", b"still", b""]
    thread.join(5)


def test_heartbeats_are_answered_so_a_quiet_connection_lasts(pinging_router) -> None:  # noqa: ANN001
    """The ROUTER pings every 50 ms and drops a connection unanswered for 150 ms; ours is quiet for 1 s."""
    socket, endpoint = pinging_router
    with watched_connection(socket, endpoint) as (connection, monitor):
        with pytest.raises(TimeoutError):
            connection.receive(time.monotonic() + 1.0)  # PINGs came and were answered meanwhile
        assert_still_answered(socket, connection, monitor)


def test_an_idle_connection_is_found_closed_once_the_router_hung_up_on_it(pinging_router) -> None:  # noqa: ANN001
    """Nobody reads an idle connection, so its PINGs go unanswered and the ROUTER drops it after its timeout:
    ``still_open`` says so without waiting; while the ROUTER has not, it answers the PINGs that came."""
    socket, endpoint = pinging_router
    with watched_connection(socket, endpoint) as (connection, monitor):
        assert connection.still_open()
        assert monitor.poll(5000), "the ROUTER kept a connection that answered no PING"
        deadline = time.monotonic() + 5  # its FIN may come a moment after the ROUTER's event
        while connection.still_open():
            assert time.monotonic() < deadline, "a connection the ROUTER closed was still open"
            time.sleep(0.01)


def test_pings_answered_between_requests_keep_an_idle_connection_open(pinging_router) -> None:  # noqa: ANN001
    """``still_open`` called more often than the ROUTER's timeout answers each PING: the connection lasts, and
    a request on it after 1 s is answered there (the PINGs did not pass for its reply)."""
    socket, endpoint = pinging_router
    with watched_connection(socket, endpoint) as (connection, monitor):
        until = time.monotonic() + 1.0
        while time.monotonic() < until:
            assert connection.still_open()
            time.sleep(0.02)
        assert_still_answered(socket, connection, monitor)


def test_nobody_listening_is_a_timeout_at_the_deadline(router) -> None:  # noqa: ANN001
    _, endpoint = router
    free = endpoint.rsplit(":", 1)[0] + ":1"  # port 1: nobody there, refused at once, tried until the deadline
    began = time.monotonic()
    with pytest.raises(TimeoutError):
        Connection(free, began + 0.4)
    assert time.monotonic() - began >= 0.4


def test_a_keyed_member_is_told_apart_from_no_member(router) -> None:  # noqa: ANN001
    socket, endpoint = router
    public, secret = zmq.curve_keypair()
    socket.setsockopt(zmq.CURVE_SERVER, 1)
    socket.setsockopt(zmq.CURVE_SECRETKEY, secret)
    port = socket.bind_to_random_port("tcp://127.0.0.1")  # the mechanism applies to what binds after it is set
    with pytest.raises(ZmtpError, match="--keys"):  # it hangs up, or first names its mechanism
        Connection(f"tcp://127.0.0.1:{port}", time.monotonic() + 5)


def test_a_peer_that_is_not_zmtp_is_refused(router) -> None:  # noqa: ANN001
    import socket as sockets

    listener = sockets.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]

    def serve() -> None:
        peer, _ = listener.accept()
        peer.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n" + bytes(64))
        time.sleep(0.5)
        peer.close()
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        with pytest.raises(ZmtpError, match="not a ZMTP 3 peer"):
            Connection(f"tcp://127.0.0.1:{port}", time.monotonic() + 5)
    finally:
        thread.join(5)
        listener.close()


def test_a_deadline_between_the_frames_of_a_message_loses_none_of_it() -> None:
    """A message whose bytes come in pieces, a deadline passing after each: the next receive goes on from
    where the last stopped, and the message comes whole."""
    import socket as sockets

    from leader_elect.node.zmtp import GREETING, READY

    listener = sockets.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    message = bytes([1, 3]) + b"abc" + bytes([2]) + (300).to_bytes(8, "big") + b"y" * 300  # MORE, then LONG
    done = threading.Event()

    def serve() -> None:
        peer, _ = listener.accept()
        peer.sendall(GREETING + READY)
        for i in range(0, len(message), 7):  # a few bytes at a time, each after the client's deadline passed
            time.sleep(0.02)
            peer.sendall(message[i:i + 7])
        done.wait(5)
        peer.close()
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    connection = Connection(f"tcp://127.0.0.1:{port}", time.monotonic() + 5)
    try:
        got = None
        give_up = time.monotonic() + 60
        while got is None and time.monotonic() < give_up:
            try:
                got = connection.receive(time.monotonic() + 0.005)
            except TimeoutError:
                continue
        assert got == [b"abc", b"y" * 300]
    finally:
        done.set()
        connection.close()
        thread.join(5)
        listener.close()
