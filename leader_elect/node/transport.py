"""The member's sockets: one ROUTER for everything that comes in, one DEALER per neighbour out.

Routing identities are ZeroMQ's own, one per connection (no ``ZMQ_IDENTITY`` on DEALERs, no
``ROUTER_HANDOVER``): a neighbour is whoever its messages say it is, so nothing a sender does
with identities can steal or strand a connection (docs/PROTOCOL.md, "Links"). ZMTP
heartbeats close a connection whose peer stopped answering (a cut link, a frozen process)
and DEALERs redial. A socket monitor on each DEALER reports a connection that closes after its
handshake (a neighbour's process died: the kernel closes its sockets) as a lost link. The guard
(``auth.CurveGuard`` with ``--keys``, else ``auth.OpenDoor``) makes every socket CurveZMQ and
answers ZAP; the fault injector (inactive unless asked) drops or delays what goes out. Nothing
here knows the member's state machine.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator

import zmq

from ..core import defaults
from ..core.protocol import MAX_ESTIMATES_BYTES
from .auth import Guard
from .faults import FaultInjector
from .monitor import recv_event

PEER_SEND_HWM = 64
#: What the ROUTER takes (ZMQ_MAXMSGSIZE): the largest ESTIMATES frame decoding takes, above every JSON message.
MAX_MESSAGE_BYTES = MAX_ESTIMATES_BYTES
MAX_DRAIN = 1000  # messages handled between two tick checks, so ticks are never starved
BYE_LINGER_MS = 300
REDIAL_S = 2.0
#: ZMTP heartbeats on every peer and control connection: a connection whose peer has not
#: answered a PING for HEARTBEAT_TIMEOUT_MS (a cut link, a stopped process) is closed, and a
#: DEALER redials. Without them a half-open TCP connection is kept for many minutes.
HEARTBEAT_IVL_MS = 500
HEARTBEAT_TIMEOUT_MS = 1500
# Our links to our neighbours PING far more often (``defaults.peer_heartbeat_ms``: every 100 ms, given up after
# 100 ms at the default 250 ms of failure detection), so that a neighbour whose host went silent (a stopped
# process, a dead host, a cut link: no FIN, no RST) is dropped as a lost link instead of after the whole
# staleness (docs/OPERATIONS.md, "The defaults and their limits"). libzmq's I/O thread answers a PING, not
# the member's Python: a slow round, a pause of the collector or a loaded machine does not delay it, and a
# lossy link drops messages, not TCP's segments. A link whose round trip can exceed 0.4 of the detection
# needs a longer one (``--detect-ms``). The other side of the link (the neighbour's ROUTER, and control
# connections, whose clients answer PINGs in Python) keeps the defaults above.

#: A connect that gets no answer (SYN dropped by a partition) is abandoned after this and
#: retried RECONNECT_IVL_MS later, so a healed link is used again within about a second.
CONNECT_TIMEOUT_MS = 1000
RECONNECT_IVL_MS = 100

#: What a DEALER's monitor reports: a link is up once its handshake (CURVE's too) succeeded, and
#: lost when that connection closes; a dial that fails (nobody listening yet) is neither.
LINK_EVENTS = zmq.EVENT_HANDSHAKE_SUCCEEDED | zmq.EVENT_DISCONNECTED

#: A connection to our ROUTER whose handshake just succeeded (a control client, or a neighbour dialling again)
#: ends a rest: until its request has come (``request_served``), for at most ACCEPT_WINDOW_S, any message wakes
#: the member, so a request made on a new connection is answered when it arrives rather than at the next round
#: (up to a rest later), also from a client that the machine's load delays between its handshake and its
#: request. Outside that window peer messages never wake a rest.
ACCEPT_EVENTS = zmq.EVENT_HANDSHAKE_SUCCEEDED
ACCEPT_WINDOW_S = 1.0

#: zmq's flags as plain ints: combined as enums (``zmq.SNDMORE | flags``, ``get(EVENTS) & POLLIN``) each
#: costs an enum construction, several per message on a member's hottest path (profiled).
_EVENTS, _POLLIN, _NOBLOCK = int(zmq.EVENTS), int(zmq.POLLIN), int(zmq.NOBLOCK)
_MORE_NOBLOCK = int(zmq.SNDMORE) | _NOBLOCK

Incoming = tuple[list[bytes], bytes | None]  # frames (envelope first), the CURVE key it came with


def send_frames(socket: zmq.Socket, frames: list[bytes]) -> None:
    """``send_multipart(frames, NOBLOCK)`` without its per-frame checks and enum arithmetic (our frames
    are bytes). zmq queues a multipart message whole or not at all: ``zmq.Again`` comes, if at all, on
    its first frame."""
    last = len(frames) - 1
    for index in range(last):
        socket.send(frames[index], _MORE_NOBLOCK)
    socket.send(frames[last], _NOBLOCK)


def set_heartbeats(socket: zmq.Socket, ivl_ms: int = HEARTBEAT_IVL_MS, timeout_ms: int = HEARTBEAT_TIMEOUT_MS) -> None:
    """ZMTP PINGs every ``ivl_ms``, and closing a connection whose peer has not answered for ``timeout_ms``;
    the peer is asked to close it after HEARTBEAT_TIMEOUT_MS without our PINGs (their TTL)."""
    socket.setsockopt(zmq.HEARTBEAT_IVL, ivl_ms)
    socket.setsockopt(zmq.HEARTBEAT_TIMEOUT, timeout_ms)
    socket.setsockopt(zmq.HEARTBEAT_TTL, HEARTBEAT_TIMEOUT_MS)


class Transport:
    def __init__(self, bind: str, context: zmq.Context, guard: Guard, faults: FaultInjector,
                 is_neighbour: Callable[[str], bool], on_unkeyed: Callable[[str], None], detect_s: float) -> None:
        """``detect_s``: the failure detection (the least staleness of the member's elections), which the
        heartbeats of our links to our neighbours are timed from."""
        self.bind = bind
        self.peer_heartbeat_ivl_ms, self.peer_heartbeat_timeout_ms = defaults.peer_heartbeat_ms(detect_s * 1000)
        self.is_neighbour = is_neighbour  # a silent seed is redialled under CURVE (see _transmit)
        self.context = context
        self.guard = guard
        self.faults = faults
        self.on_unkeyed = on_unkeyed  # told once per endpoint we cannot dial for want of its key
        self.messages_out = 0
        self.send_drops = 0
        self.router = context.socket(zmq.ROUTER)
        self.router.setsockopt(zmq.ROUTER_MANDATORY, 1)
        self.router.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        set_heartbeats(self.router)
        guard.serve(self.router)
        # A socket has one monitor: the ROUTER's reports accepted connections to us, the rest to the guard.
        self.router_monitor = self.router.get_monitor_socket(ACCEPT_EVENTS | guard.router_events)
        self.router.bind(bind)
        self.peers: dict[str, zmq.Socket] = {}
        self.monitors: dict[str, zmq.Socket] = {}  # endpoint -> its DEALER's monitor (PAIR)
        self.monitored: dict[zmq.Socket, str] = {}  # and back, for the poller
        self.links_up: set[str] = set()
        self.lost: list[str] = []  # links lost since take_lost
        self.dialled_at: dict[str, float] = {}
        self.accepting_until = 0.0  # monotonic: until then any message ends a wait (ACCEPT_WINDOW_S)
        self.awaited = 0  # connections accepted whose request has not come yet
        self.unkeyed: set[str] = set()
        self.poller = zmq.Poller()
        self.poller.register(self.router, zmq.POLLIN)
        self.poller.register(self.router_monitor, zmq.POLLIN)
        # What ``wait`` sleeps on outside an accept window: the monitors and the guard's sockets (a handshake
        # waits for its ZAP reply), all quiet unless a connection comes or goes.
        self.link_poller = zmq.Poller()
        self.link_poller.register(self.router_monitor, zmq.POLLIN)
        for socket in guard.sockets():
            self.poller.register(socket, zmq.POLLIN)
            self.link_poller.register(socket, zmq.POLLIN)

    # --- in -------------------------------------------------------------------------

    def wait(self, until: float) -> bool:
        """Sleep until ``until`` (monotonic), then take what arrived; serve the guard's sockets; True if
        the ROUTER may have input (``drain`` looks).

        It does not wake for each message: the member reads its neighbours' estimates only at
        its tick, so waking once a tick and taking everything that arrived costs one poll per
        tick instead of one per message (the poll was most of an idle member's CPU, measured
        with py-spy). It does wake for a link that comes or goes (the monitors, quiet otherwise):
        a lost link ends a rest at once (the daemon's loop), instead of up to a rest later; and
        for a connection to the ROUTER, after which it wakes for any message until the request has
        come (at most ACCEPT_WINDOW_S), so that a request made on a new connection, as every command
        makes it, is answered when it arrives. One kept open (``watch``, a client's own socket) waits at most a tick (a
        rest, while the member rests). One poll a round: what the sleep's poll reports is what is
        served (a second poll of every socket after it was a quarter of a resting round's syscalls).
        """
        due = self.faults.next_due()
        wake = until if due is None else min(until, due)
        now = time.monotonic()
        pause = wake - now
        if pause > 0 and now >= self.accepting_until:
            self.awaited = 0  # the window is over: a neighbour's redial, which sends no request, is not awaited
            # Whole milliseconds, rounded up: a tick up to 1 ms late (the next is still due on time,
            # the loop counts from when it was due), rather than a second wake-up to sleep the rest.
            ready = dict(self.link_poller.poll(math.ceil(pause * 1000)))
            self._serve(ready)
            return True  # the ROUTER was not polled: drain looks
        ready = dict(self.poller.poll(math.ceil(pause * 1000) if pause > 0 else 0))
        self._serve(ready)
        return self.router in ready

    def _serve(self, ready: dict[zmq.Socket, int]) -> None:
        """The monitors' and the guard's sockets that a poll found ready."""
        for socket in ready:
            if socket in self.monitored:
                self._link_events(socket)
            elif socket is self.router_monitor:
                self._router_events()
            elif socket is not self.router:
                self.guard.handle(socket)

    def _router_events(self) -> None:
        """Take the ROUTER monitor's events: a connection accepted opens the accept window, a failed
        handshake goes to the guard."""
        while self.router_monitor.get(_EVENTS) & _POLLIN:
            event = recv_event(self.router_monitor)
            if event.event == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                self.accepting_until = time.monotonic() + ACCEPT_WINDOW_S
                self.awaited += 1
            else:
                self.guard.router_event(event)

    def request_served(self) -> None:
        """A control request was answered: once every accepted connection's has come, the window closes (a
        benchmark asking every member every 10 ms kept them all waking for every peer message)."""
        self.awaited = max(0, self.awaited - 1)
        if not self.awaited:
            self.accepting_until = 0.0

    def _link_events(self, monitor: zmq.Socket) -> None:
        endpoint = self.monitored[monitor]
        while monitor.get(_EVENTS) & _POLLIN:
            event = recv_event(monitor).event
            if event == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                self.links_up.add(endpoint)
            elif event == zmq.EVENT_DISCONNECTED and endpoint in self.links_up:
                self.links_up.discard(endpoint)
                self.lost.append(endpoint)

    def take_lost(self) -> list[str]:
        """The endpoints whose link closed after it had been up, since the last call."""
        lost, self.lost = self.lost, []
        return lost

    def drain(self) -> Iterator[Incoming]:
        """What the ROUTER holds now, at most MAX_DRAIN messages."""
        for _ in range(MAX_DRAIN):
            if not self.router.get(_EVENTS) & _POLLIN:
                return
            if not self.guard.keyed:
                yield self.router.recv_multipart(_NOBLOCK), None
                continue
            parts = self.router.recv_multipart(_NOBLOCK, copy=False)
            user = parts[-1].get("User-Id")  # the client key ZAP admitted this connection with
            yield [part.bytes for part in parts], user.encode() if user else None

    # --- out ------------------------------------------------------------------------

    def send_peer(self, endpoint: str, frames: list[bytes]) -> None:
        """Through the fault injector (a no-op unless asked), then our DEALER to ``endpoint``."""
        for target, ready in self.faults.submit(time.monotonic(), endpoint, frames):
            self._transmit(target, ready)

    def send_due(self, now: float) -> None:
        """Messages the fault injector delayed that are due now."""
        for endpoint, frames in self.faults.due(now):
            self._transmit(endpoint, frames)

    def _transmit(self, endpoint: str, frames: list[bytes]) -> None:
        socket = self.peers.get(endpoint)
        if socket is not None and self.guard.keyed and not self.is_neighbour(endpoint) and \
                time.monotonic() - self.dialled_at.get(endpoint, 0.0) > REDIAL_S:
            # A CURVE server that refused our key closes the connection for good (libzmq does not
            # redial after a ZAP 400), so a seed that stays silent is dialled afresh: once our key
            # is added to its allowlist, we get in without a restart.
            self.forget(endpoint)
            socket = None
        if socket is None:
            socket = self._dial(endpoint)
            if socket is None:
                self.send_drops += 1
                return
        try:
            send_frames(socket, frames)
            self.messages_out += 1
        except zmq.Again:
            self.send_drops += 1

    def _dial(self, endpoint: str) -> zmq.Socket | None:
        socket = self.context.socket(zmq.DEALER)
        socket.setsockopt(zmq.SNDHWM, PEER_SEND_HWM)
        socket.setsockopt(zmq.LINGER, 0)
        socket.setsockopt(zmq.CONNECT_TIMEOUT, CONNECT_TIMEOUT_MS)
        socket.setsockopt(zmq.RECONNECT_IVL, RECONNECT_IVL_MS)
        set_heartbeats(socket, self.peer_heartbeat_ivl_ms, self.peer_heartbeat_timeout_ms)
        if not self.guard.dial(socket, endpoint):
            socket.close()
            if endpoint not in self.unkeyed:
                self.unkeyed.add(endpoint)
                self.on_unkeyed(endpoint)
            return None
        monitor = socket.get_monitor_socket(LINK_EVENTS)
        self.monitors[endpoint], self.monitored[monitor] = monitor, endpoint
        self.poller.register(monitor, zmq.POLLIN)
        self.link_poller.register(monitor, zmq.POLLIN)
        socket.connect(endpoint)
        self.dialled_at[endpoint] = time.monotonic()
        self.peers[endpoint] = socket
        return socket

    def reply(self, envelope: list[bytes], frames: list[bytes]) -> bool:
        """To a control client on the connection it asked on; False if it is gone or not reading."""
        try:
            self.router.send_multipart([*envelope, *frames], zmq.NOBLOCK)
            self.messages_out += 1
            return True
        except (zmq.Again, zmq.ZMQError):
            self.send_drops += 1
            return False

    def forget(self, endpoint: str) -> None:
        """Close our DEALER to ``endpoint`` (a neighbour gone, a revoked key)."""
        socket = self.peers.pop(endpoint, None)
        if socket is not None:
            self._unmonitor(endpoint, socket)
            socket.close()

    def _unmonitor(self, endpoint: str, socket: zmq.Socket) -> None:
        monitor = self.monitors.pop(endpoint)
        del self.monitored[monitor]
        self.poller.unregister(monitor)
        self.link_poller.unregister(monitor)
        socket.disable_monitor()
        monitor.close(linger=0)
        self.links_up.discard(endpoint)

    def reload_keys(self, now: float, force: bool) -> list[str]:
        """Re-read the allowlist when due; the endpoints whose connections it revoked (now closed)."""
        if not self.guard.maybe_reload(now, force=force):
            return []
        revoked = self.guard.revoked_endpoints(list(self.peers))
        for endpoint in revoked:
            self.forget(endpoint)
        return revoked

    def linger_for_bye(self) -> None:
        for socket in self.peers.values():
            socket.setsockopt(zmq.LINGER, BYE_LINGER_MS)

    def close(self) -> None:
        for endpoint, socket in self.peers.items():
            self._unmonitor(endpoint, socket)
            socket.close()
        self.peers.clear()
        self.poller.unregister(self.router_monitor)
        self.link_poller.unregister(self.router_monitor)
        self.router.disable_monitor()
        self.router_monitor.close(linger=0)
        self.router.close(linger=0)
        self.guard.close()
