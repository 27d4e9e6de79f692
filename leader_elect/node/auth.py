"""CurveZMQ for a member daemon: encryption, who may connect, who may do what.

This is transport edge only; the member state machine never sees a key. The daemon
owns one ``CurveGuard`` when started with ``--keys DIR``:

* its ROUTER is a CURVE server with the member's own key pair; every outgoing DEALER
  is a CURVE client with the same pair and the server key of the endpoint it dials
  (from the allowlist, or learned from that member's own authenticated messages);
* a ZAP handler, served on the daemon's own poll loop (no thread), admits a
  connection only if its client key is in the allowlist, and counts each refusal;
* every message is checked against the *current* allowlist again, so a revoked key
  is refused from the next message on, even over a connection made before;
* the ROUTER's socket monitor (the transport's: a socket has one) hands it the handshakes
  that fail before ZAP (a client without CURVE, or one that has the wrong server key), which
  it counts (``router_events``, ``router_event``).

Authorisation (docs/SECURITY.md): a member key may send peer messages only for the
endpoint its certificate names, and may ask read-only questions; a client key may ask
anything (including SET-ID) but may not speak as a peer.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import zmq
import zmq.utils.z85

from .keys import CLIENT, MEMBER, KeyFileError, KeyRing, directory_signature, own_member_key
from .monitor import MonitorEvent

ZAP_ENDPOINT = "inproc://zeromq.zap.01"
ZAP_DOMAIN = b"leader-elect"
RELOAD_CHECK_S = 1.0
HANDSHAKE_FAILURES = (zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL |
                      zmq.EVENT_HANDSHAKE_FAILED_AUTH)
READ_ONLY_REQUESTS = (b"LEADER?", b"STATUS?", b"WATCH")


@dataclass(frozen=True)
class Refusal:
    """A refused connection or message: ``reason`` is the reject counter's key."""

    reason: str
    detail: str


class CurveGuard:
    keyed = True

    @property
    def allowed_keys(self) -> int:
        return len(self.ring.keys)

    def __init__(self, directory: str | Path, endpoint: str, context: zmq.Context,
                 on_refusal: Callable[[Refusal], None], on_log: Callable[[str], None]) -> None:
        self.directory = Path(directory)
        self.public, self.secret = own_member_key(self.directory, endpoint)
        self.ring = KeyRing.load(self.directory)
        self.signature = directory_signature(self.directory)
        self.next_check = time.monotonic() + RELOAD_CHECK_S
        self.learned: dict[str, bytes] = {}  # endpoint -> server key seen on that member's own messages
        self.on_refusal = on_refusal
        self.on_log = on_log
        self.zap = context.socket(zmq.REP)
        self.zap.setsockopt(zmq.LINGER, 0)
        self.zap.bind(ZAP_ENDPOINT)  # before any CURVE socket, so no handshake can pass unchecked

    #: The ROUTER monitor's events it is handed (``router_event``).
    router_events = HANDSHAKE_FAILURES

    # --- sockets ----------------------------------------------------------------

    def serve(self, router: zmq.Socket) -> None:
        """Make ``router`` a CURVE server whose clients ZAP must admit."""
        router.setsockopt(zmq.ZAP_DOMAIN, ZAP_DOMAIN)
        router.setsockopt(zmq.CURVE_SECRETKEY, self.secret)
        router.setsockopt(zmq.CURVE_PUBLICKEY, self.public)
        router.setsockopt(zmq.CURVE_SERVER, 1)

    def dial(self, socket: zmq.Socket, endpoint: str) -> bool:
        """Set CURVE client keys on a new DEALER for ``endpoint``; False if its server key is unknown."""
        server = self.server_key(endpoint)
        if server is None:
            return False
        socket.setsockopt(zmq.CURVE_SECRETKEY, self.secret)
        socket.setsockopt(zmq.CURVE_PUBLICKEY, self.public)
        socket.setsockopt(zmq.CURVE_SERVERKEY, server)
        return True

    def server_key(self, endpoint: str) -> bytes | None:
        key = self.ring.for_endpoint(endpoint)
        if key is not None:
            return key.public
        learned = self.learned.get(endpoint)
        return learned if learned is not None and self.ring.by_public(learned) is not None else None

    def sockets(self) -> list[zmq.Socket]:
        return [self.zap]

    def close(self) -> None:
        self.zap.close(linger=0)

    # --- the poll loop's work -----------------------------------------------------

    def handle(self, socket: zmq.Socket) -> None:
        if socket is self.zap:
            self._answer_zap()

    def _answer_zap(self) -> None:
        """ZAP (RFC 27): admit a CURVE client whose public key is on the current allowlist."""
        while self.zap.get(zmq.EVENTS) & zmq.POLLIN:
            request = self.zap.recv_multipart(zmq.NOBLOCK)
            version, request_id, _domain, address, _identity, mechanism = (request + [b""] * 6)[:6]
            credentials = request[6:]
            key = z85(credentials[0]) if mechanism == b"CURVE" and credentials and len(credentials[0]) == 32 else None
            allowed = key is not None and self.ring.by_public(key) is not None
            if allowed:
                self.zap.send_multipart([version, request_id, b"200", b"OK", key, b""])  # type: ignore[list-item]
                continue
            self.zap.send_multipart([version, request_id, b"400", b"key not allowed", b"", b""])
            who = key.decode() if key is not None else mechanism.decode(errors="replace")
            self.on_refusal(Refusal("auth-denied", f"connection from {address.decode(errors='replace')} "
                                                   f"with key {who} is not on the allowlist"))

    def router_event(self, event: MonitorEvent) -> None:
        """A handshake that failed on the ROUTER: counted, unless ZAP refused it (and counted it already)."""
        if event.event & HANDSHAKE_FAILURES and event.event != zmq.EVENT_HANDSHAKE_FAILED_AUTH:
            self.on_refusal(Refusal("handshake-failed", f"handshake from {event.endpoint.decode()} failed "
                                                        f"(error {event.value}): no CURVE, or a wrong key"))

    def maybe_reload(self, now: float, force: bool = False) -> bool:
        """Re-read the allowlist when the key directory changed (checked once a second) or on SIGHUP.

        True when a new allowlist took effect (the caller then drops connections it revoked).
        """
        if not force and now < self.next_check:
            return False
        self.next_check = now + RELOAD_CHECK_S
        signature = directory_signature(self.directory)
        if signature == self.signature and not force:
            return False
        self.signature = signature
        try:
            ring = KeyRing.load(self.directory)
        except KeyFileError as error:
            self.on_log(f"allowlist NOT reloaded, keeping the previous one: {error}")
            return False
        removed = {k.public for k in self.ring.keys} - {k.public for k in ring.keys}
        added = {k.public for k in ring.keys} - {k.public for k in self.ring.keys}
        self.ring = ring
        self.on_log(f"allowlist reloaded: {len(ring.keys)} keys ({len(added)} added, {len(removed)} revoked)")
        return True

    # --- authorisation ---------------------------------------------------------------

    def check_peer(self, user: bytes | None, endpoint: str) -> Refusal | None:
        """A peer message claiming ``endpoint`` must come from that endpoint's member key."""
        key = self.ring.by_public(user) if user else None
        if key is None:
            return Refusal("revoked-key", f"peer message from key {_show(user)}, no longer on the allowlist")
        if key.role != MEMBER:
            return Refusal("forbidden", f"client key {key.name} may not send peer messages")
        if key.endpoint != endpoint:
            return Refusal("key-mismatch", f"key {key.name} is the key of {key.endpoint}, not of {endpoint}")
        self.learned[endpoint] = key.public
        return None

    def check_control(self, user: bytes | None, request_type: bytes) -> Refusal | None:
        key = self.ring.by_public(user) if user else None
        if key is None:
            return Refusal("revoked-key", f"control request from key {_show(user)}, no longer on the allowlist")
        if key.role != CLIENT and request_type not in READ_ONLY_REQUESTS:
            return Refusal("forbidden", f"member key {key.name} may not send {request_type.decode()}")
        return None

    def revoked_endpoints(self, endpoints: list[str]) -> list[str]:
        """Endpoints we dial whose server key is no longer allowed: their sockets must go."""
        return [e for e in endpoints if self.server_key(e) is None]


class OpenDoor:
    """The guard of a member run without ``--keys``: plain sockets, everybody admitted."""

    keyed = False
    allowed_keys = 0
    router_events = 0  # it counts nothing of the ROUTER's handshakes

    def router_event(self, event: MonitorEvent) -> None:  # pragma: no cover - it is handed none
        pass

    def serve(self, router: zmq.Socket) -> None:
        pass

    def dial(self, socket: zmq.Socket, endpoint: str) -> bool:
        return True

    def sockets(self) -> list[zmq.Socket]:
        return []

    def handle(self, socket: zmq.Socket) -> None:  # pragma: no cover - it owns no sockets
        pass

    def maybe_reload(self, now: float, force: bool = False) -> bool:
        return False

    def revoked_endpoints(self, endpoints: list[str]) -> list[str]:
        return []

    def check_peer(self, user: bytes | None, endpoint: str) -> Refusal | None:
        return None

    def check_control(self, user: bytes | None, request_type: bytes) -> Refusal | None:
        return None

    def close(self) -> None:
        pass


Guard = CurveGuard | OpenDoor


def z85(raw: bytes) -> bytes:
    return zmq.utils.z85.encode(raw)


def _show(user: bytes | None) -> str:
    return user.decode(errors="replace") if user else "(none)"
