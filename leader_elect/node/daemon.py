"""The member daemon: a thin ZeroMQ and timer edge around the pure ``Member``.

One ROUTER socket bound at the member's endpoint serves peers (their DEALERs) and
control clients (REQ or DEALER). Peer traffic goes out through one DEALER per
neighbour endpoint. A neighbour is whoever its messages say it is (the ``endpoint``
field); ZeroMQ routing identities are left to ZeroMQ, one per connection, so nothing a
sender does with identities can steal or strand another member's connection
(docs/PROTOCOL.md, "Links"). With ``--keys DIR`` every socket is CurveZMQ and
``auth.CurveGuard`` binds each connection's key to the endpoint it may speak for
(docs/SECURITY.md). ZMTP heartbeats close connections whose peer stopped answering
(a partition, a frozen process), and DEALERs redial. The tick timer runs on
``time.monotonic``, so a jump of the wall clock changes nothing. SIGTERM/SIGINT: BYE to
every neighbour, exit 0; SIGHUP reloads the allowlist.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zmq

from ..core import defaults
from ..core.member import Member, MemberConfig, MemberEvent, Step, tick_fields
from ..core.protocol import (
    LeaderRequest,
    Message,
    ProtocolError,
    Reply,
    SetIdRequest,
    StatusRequest,
    WatchRequest,
    decode,
    encode,
)
from ..record.writer import MAX_RAW_BYTES, Recorder, b64, group_sends
from .auth import CurveGuard, Refusal
from .eventlog import EventLog
from .faults import FaultInjector
from .metrics import MetricsServer

WATCH_LEASE_S = 10.0
MAX_WATCHERS = 64
MAX_DRAIN = 1000  # messages handled between two tick checks, so ticks are never starved
PEER_SEND_HWM = 64
BYE_LINGER_MS = 300
METRICS_EVERY_TICKS = 10
REDIAL_S = 2.0
#: ZMTP heartbeats on every peer and control connection: a connection whose peer has not
#: answered a PING for HEARTBEAT_TIMEOUT_MS (a cut link, a stopped process) is closed, and a
#: DEALER redials. Without them a half-open TCP connection is kept for many minutes.
HEARTBEAT_IVL_MS = 500
HEARTBEAT_TIMEOUT_MS = 1500
#: A connect that gets no answer (SYN dropped by a partition) is abandoned after this and
#: retried RECONNECT_IVL_MS later, so a healed link is used again within about a second.
CONNECT_TIMEOUT_MS = 1000
RECONNECT_IVL_MS = 100
#: Requests whose message type is one of these never get a reply: peers do not read
#: what members send back, and answering a REPLY could start a loop.
UNANSWERED_TYPES = (b"HELLO", b"ESTIMATE", b"BYE", b"REPLY")


@dataclass
class Counters:
    messages_in: int = 0
    messages_out: int = 0
    send_drops: int = 0
    control_requests: int = 0
    late_ticks: int = 0
    rejects: Counter[str] = field(default_factory=Counter)

    def to_dict(self) -> dict[str, Any]:
        return {"messages_in": self.messages_in, "messages_out": self.messages_out, "send_drops": self.send_drops,
                "control_requests": self.control_requests, "late_ticks": self.late_ticks,
                "rejects": dict(self.rejects), "rejects_total": sum(self.rejects.values())}


def set_heartbeats(socket: zmq.Socket) -> None:
    """ZMTP PINGs, and closing a connection whose peer stopped answering them."""
    socket.setsockopt(zmq.HEARTBEAT_IVL, HEARTBEAT_IVL_MS)
    socket.setsockopt(zmq.HEARTBEAT_TIMEOUT, HEARTBEAT_TIMEOUT_MS)
    socket.setsockopt(zmq.HEARTBEAT_TTL, HEARTBEAT_TIMEOUT_MS)


def error_reply(reason: str, detail: str) -> Reply:
    """The one shape of every error answer: a stable ``reason`` key and a readable ``error``."""
    return Reply("error", {"error": f"{reason}: {detail}" if detail else reason, "reason": reason})


class MemberDaemon:
    def __init__(self, config: MemberConfig, bind: str, seeds: tuple[str, ...] = (), tick_ms: float = defaults.TICK_MS,
                 context: zmq.Context | None = None, quiet: bool = False,
                 recorder_factory: Callable[[dict[str, Any]], Recorder] | None = None,
                 faults: FaultInjector | None = None, keys: str | os.PathLike | None = None,
                 log_format: str = "text", metrics: MetricsServer | None = None) -> None:
        self.member = Member(config, seeds)
        self.faults = faults if faults is not None and faults.active else None
        self.input_seq = 0
        self.bind = bind
        self.tick_s = tick_ms / 1000.0
        self.events_log = EventLog(config.member_id, log_format, quiet)
        self.metrics = metrics
        self.tick_lag_s = 0.0
        self.context = context or zmq.Context.instance()
        self.context.setsockopt(zmq.LINGER, 0)
        self.counters = Counters()
        self.guard = CurveGuard(keys, bind, self.context, self._refused, self._log) if keys is not None else None
        self.router = self.context.socket(zmq.ROUTER)
        self.router.setsockopt(zmq.ROUTER_MANDATORY, 1)
        # No ROUTER_HANDOVER and no identities chosen by peers: ZeroMQ gives every connection its own
        # routing id, so a connection can neither be taken over nor lose the one it has.
        self.router.setsockopt(zmq.MAXMSGSIZE, 64 * 1024)
        set_heartbeats(self.router)
        if self.guard is not None:
            self.guard.serve(self.router)
        self.router.bind(bind)
        self.peers: dict[str, zmq.Socket] = {}
        self.watchers: dict[bytes, float] = {}
        self.reload_requested = False
        self.dialled_at: dict[str, float] = {}
        self.unkeyed: set[str] = set()  # endpoints we could not dial for want of a key (logged once)
        self.stopping = False
        self.started_at = time.monotonic()
        header = {"config": config.to_dict(), "seeds": list(self.member.seeds), "tick_ms": tick_ms, "bind": bind,
                  "process": f"{os.getpid()}-{time.time_ns()}"}
        self.recorder = recorder_factory(header) if recorder_factory is not None else None

    # --- main loop ------------------------------------------------------------

    def request_stop(self, *_: Any) -> None:
        self.stopping = True

    def request_reload(self, *_: Any) -> None:
        self.reload_requested = True

    def run(self) -> int:
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGHUP, self.request_reload)
        self._log(f"up at {self.bind} (tick {self.tick_s * 1000:g} ms, seeds {list(self.member.seeds)}"
                  f"{', CURVE' if self.guard is not None else ''})", "up", bind=self.bind)
        if self.metrics is not None:
            self.metrics.publish(self.metrics_snapshot())
        self._feed("start", self.member.start)
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        for socket in self.guard.sockets() if self.guard is not None else ():
            poller.register(socket, zmq.POLLIN)
        next_tick = time.monotonic() + self.tick_s
        try:
            while not self.stopping:
                # Whole milliseconds, rounded up: a fractional timeout would be truncated to 0
                # by zmq_poll and spin the CPU until the tick is due.
                wake = next_tick
                if self.faults is not None and self.faults.next_due() is not None:
                    wake = min(wake, self.faults.next_due())  # type: ignore[type-var]
                wait_ms = max(0, math.ceil((wake - time.monotonic()) * 1000.0))
                ready = dict(poller.poll(wait_ms))
                if self.guard is not None:
                    for socket in ready:
                        if socket is not self.router:
                            self.guard.handle(socket)
                if self.router in ready:
                    self._drain()
                now = time.monotonic()
                if self.guard is not None:
                    self._maybe_reload(now)
                if self.faults is not None:
                    for endpoint, frames in self.faults.due(now):
                        self._transmit(endpoint, frames)
                if now >= next_tick:
                    self.tick_lag_s = now - next_tick
                    self._feed("tick", self.member.tick)
                    if self.metrics is not None and self.member.ticks % METRICS_EVERY_TICKS == 0:
                        self.metrics.publish(self.metrics_snapshot())
                    if self.recorder is not None:
                        self.recorder.maybe_flush()
                    next_tick += self.tick_s
                    if now - next_tick > 5 * self.tick_s:  # far behind (suspended?): skip, do not burst
                        self.counters.late_ticks += 1
                        next_tick = now + self.tick_s
            self._leave()
        finally:
            self.close()
        return 0

    def _leave(self) -> None:
        step = self._feed("leave", self.member.leave)
        self._log(f"leaving: BYE to {len(step.sends)} neighbour(s)", "leaving")
        for socket in self.peers.values():
            socket.setsockopt(zmq.LINGER, BYE_LINGER_MS)

    def close(self) -> None:
        for socket in self.peers.values():
            socket.close()
        self.peers.clear()
        self.router.close(linger=0)
        if self.guard is not None:
            self.guard.close()
        if self.metrics is not None:
            self.metrics.close()
            self.metrics = None
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    # --- input ----------------------------------------------------------------

    def _drain(self) -> None:
        for _ in range(MAX_DRAIN):
            if not self.router.get(zmq.EVENTS) & zmq.POLLIN:
                return
            if self.guard is None:
                self._handle(self.router.recv_multipart(zmq.NOBLOCK))
                continue
            parts = self.router.recv_multipart(zmq.NOBLOCK, copy=False)
            user = parts[-1].get("User-Id")  # the client key ZAP admitted this connection with
            self._handle([part.bytes for part in parts], user.encode() if user else None)

    def _maybe_reload(self, now: float) -> None:
        assert self.guard is not None
        reloaded = self.guard.maybe_reload(now, force=self.reload_requested)
        self.reload_requested = False
        if not reloaded:
            return
        for endpoint in self.guard.revoked_endpoints(list(self.peers)):
            self._log(f"closing the connection to {endpoint}: its key is no longer on the allowlist")
            self.peers.pop(endpoint).close()

    def _refused(self, refusal: Refusal) -> None:
        self._reject(refusal.reason, refusal.detail)

    def _handle(self, frames: list[bytes], user: bytes | None = None) -> None:
        if len(frames) >= 2 and frames[1] == b"":
            envelope, payload = frames[:2], frames[2:]  # REQ client
        else:
            envelope, payload = frames[:1], frames[1:]  # DEALER peer or client
        try:
            message = decode(payload)
        except ProtocolError as error:
            self._reject(error.reason, str(error), payload)
            if len(payload) < 2 or bytes(payload[1]) not in UNANSWERED_TYPES:
                # A control request that is not valid still gets its one reply, saying why.
                self._reply(envelope, error_reply(error.reason, error.detail))
            return
        if message.peer:
            refusal = self.guard.check_peer(user, message.endpoint) if self.guard is not None else None  # type: ignore[attr-defined]
            if refusal is not None:
                self._reject(refusal.reason, refusal.detail, payload)
                return
        elif self.guard is not None and not isinstance(message, Reply):
            refusal = self.guard.check_control(user, message.type)
            if refusal is not None:
                self._reject(refusal.reason, refusal.detail, payload)
                self._reply(envelope, error_reply(refusal.reason, refusal.detail))
                return
        self.counters.messages_in += 1
        if message.peer:
            raw = None
            if self.recorder is not None:
                # The body frame is the decoded fields' JSON, validated just now: embed it as it is
                # rather than encode the same fields again (this is the hottest recording path).
                frames = ",".join(f'"{b64(f)}"' for f in payload)
                raw = (b'"type":"' + message.type + b'","message":' + bytes(payload[2]) +
                       f',"frames_b64":[{frames}],"sender_b64":"{b64(envelope[0])}"'.encode())
            self._feed("receive", lambda: self.member.receive(message), raw_details=raw)
        elif isinstance(message, Reply):
            self._reject("unexpected-reply", "a REPLY sent to a member")
        else:
            self.counters.control_requests += 1
            reply = self._control(envelope, message)
            if self.recorder is not None:
                self.recorder.write("/control", {"request_type": message.type.decode(), "request": message.body(),
                                                 "reply_kind": reply.kind, "reply": reply.data})
            self._reply(envelope, reply)

    def _reject(self, reason: str, detail: str, frames: list[bytes] = ()) -> None:  # type: ignore[assignment]
        self.counters.rejects[reason] += 1
        if self.recorder is not None:
            self.recorder.write("/rejects", {"reason": reason, "detail": detail[:200],
                                             "frames_b64": [b64(f, MAX_RAW_BYTES) for f in list(frames)[:8]]})
        total = sum(self.counters.rejects.values())
        if total <= 10 or total % 1000 == 0:
            self._log(f"rejected input ({reason}): {detail[:120]} [{total} rejects so far]", "reject", "warning",
                      reason=reason, rejects_total=total)

    def _control(self, envelope: list[bytes], message: Message) -> Reply:
        if isinstance(message, LeaderRequest):
            return Reply("leader", self.member.leader_view())
        if isinstance(message, StatusRequest):
            return Reply("status", self.status())
        if isinstance(message, SetIdRequest):
            try:
                self._feed("set-id", lambda: self.member.set_id(message.id), {"new_id": message.id})
            except ValueError as error:
                return error_reply("id", str(error))
            return Reply("ok", {"id": message.id})
        if isinstance(message, WatchRequest):
            identity = envelope[0]
            if identity not in self.watchers and len(self.watchers) >= MAX_WATCHERS:
                return error_reply("watchers", f"too many watchers (limit {MAX_WATCHERS})")
            self.watchers[identity] = time.monotonic() + WATCH_LEASE_S
            return Reply("watching", {"lease_s": WATCH_LEASE_S, **self.member.leader_view()})
        return error_reply("type", f"unsupported request {message.type!r}")  # pragma: no cover

    def status(self) -> dict[str, Any]:
        config = self.member.config
        neighbours = self.member.neighbour_view()
        for entry in neighbours:
            entry["age_ms"] = entry["age_ticks"] * self.tick_s * 1000.0
        return {
            **self.member.leader_view(),
            "endpoint": self.bind,
            "joining": self.member.listening,
            "neighbours": neighbours,
            "parameters": {**config.to_dict(), "tick_ms": self.tick_s * 1000.0,
                           "k": self.member.last_tick.k if self.member.last_tick else config.kappa},
            "counters": {**self.counters.to_dict(),
                         "injected_drops": self.faults.dropped if self.faults is not None else 0},
            "duplicate_ids": sorted(self.member.duplicates),
            "uptime_s": time.monotonic() - self.started_at,
            "watchers": len(self.watchers),
        }

    # --- the one door into the state machine -------------------------------------

    def _feed(self, kind: str, call: Callable[[], Step], details: dict[str, Any] | None = None,
              raw_details: bytes | None = None) -> Step:
        """Record an input, run it through the member, record and carry out its outputs.

        Every input passes here in the order it happened, so ``leader-elect replay`` can
        feed the recorded inputs to a fresh Member and compare every output.
        """
        self.input_seq += 1
        seq = self.input_seq
        recorder = self.recorder
        if recorder is not None:
            if raw_details is not None:
                recorder.write_raw("/input", b'{"seq":%d,"kind":"%s",%s}' % (seq, kind.encode(), raw_details))
            else:
                recorder.write("/input", {"seq": seq, "kind": kind, **(details or {})})
        step = call()
        if recorder is not None:
            record = self.member.last_tick
            if kind == "tick" and record is not None:
                readout = self.member.readout
                recorder.write("/tick", {"input_seq": seq, **tick_fields(record), "leader": readout.leader,
                                         "state": readout.state})
            for group in group_sends(step.sends):
                recorder.write("/sent", {"input_seq": seq, **group})
            for event in step.events:
                recorder.write("/events", {"input_seq": seq, "kind": event.kind, "data": event.data})
        self._dispatch(step)
        return step

    # --- output ---------------------------------------------------------------

    def _dispatch(self, step: Step) -> None:
        for endpoint, message in step.sends:
            self._send_peer(endpoint, message)
        for event in step.events:
            self._on_event(event)

    def _send_peer(self, endpoint: str, message: Message) -> None:
        frames = encode(message)
        if self.faults is None:
            self._transmit(endpoint, frames)
            return
        for target, ready in self.faults.submit(time.monotonic(), endpoint, frames):
            self._transmit(target, ready)

    def _transmit(self, endpoint: str, frames: list[bytes]) -> None:
        socket = self.peers.get(endpoint)
        if socket is not None and self.guard is not None and endpoint not in self.member.neighbours and \
                time.monotonic() - self.dialled_at.get(endpoint, 0.0) > REDIAL_S:
            # A CURVE server that refused our key closes the connection for good (libzmq does not
            # redial after a ZAP 400), so a seed that stays silent is dialled afresh: once our key
            # is added to its allowlist, we get in without a restart.
            self.peers.pop(endpoint).close()
            socket = None
        if socket is None:
            socket = self.context.socket(zmq.DEALER)
            socket.setsockopt(zmq.SNDHWM, PEER_SEND_HWM)
            socket.setsockopt(zmq.LINGER, 0)
            socket.setsockopt(zmq.CONNECT_TIMEOUT, CONNECT_TIMEOUT_MS)
            socket.setsockopt(zmq.RECONNECT_IVL, RECONNECT_IVL_MS)
            set_heartbeats(socket)
            if self.guard is not None and not self.guard.dial(socket, endpoint):
                socket.close()
                self.counters.send_drops += 1
                if endpoint not in self.unkeyed:
                    self.unkeyed.add(endpoint)
                    self._log(f"cannot reach {endpoint}: no key on the allowlist is the key of that endpoint")
                return
            socket.connect(endpoint)
            self.dialled_at[endpoint] = time.monotonic()
            self.peers[endpoint] = socket
        try:
            socket.send_multipart(frames, zmq.NOBLOCK)
            self.counters.messages_out += 1
        except zmq.Again:
            self.counters.send_drops += 1

    def _reply(self, envelope: list[bytes], reply: Reply) -> None:
        try:
            self.router.send_multipart([*envelope, *encode(reply)], zmq.NOBLOCK)
            self.counters.messages_out += 1
        except (zmq.Again, zmq.ZMQError):
            self.counters.send_drops += 1

    def _on_event(self, event: MemberEvent) -> None:
        if event.kind in ("neighbour-left", "neighbour-expired"):
            endpoint = event.data["endpoint"]
            if endpoint not in self.member.seeds and endpoint in self.peers:
                self.peers.pop(endpoint).close()
        if event.kind == "duplicate-id":
            self._log(f"neighbour {event.data['endpoint']} has our id {event.data['id']}: "
                      "two members claim one ID; see docs/OPERATIONS.md", "duplicate-id-warning", "warning",
                      **event.data)
        if event.kind == "leader-changed":
            self._push_to_watchers(Reply("leader-changed", {**self.member.leader_view(), **event.data}))
        self._log(f"{event.kind} {json.dumps(event.data, sort_keys=True)}", event.kind, **event.data)

    def _push_to_watchers(self, reply: Reply) -> None:
        now = time.monotonic()
        for identity, expiry in list(self.watchers.items()):
            if expiry < now:
                del self.watchers[identity]
                continue
            try:
                self.router.send_multipart([identity, *encode(reply)], zmq.NOBLOCK)
            except (zmq.Again, zmq.ZMQError):
                del self.watchers[identity]

    def _log(self, text: str, event: str = "log", level: str = "info", **fields: Any) -> None:
        self.events_log.member_id = self.member.member_id  # IDs change at run time
        self.events_log.write(text, event, level, **fields)

    def metrics_snapshot(self) -> dict[str, Any]:
        """Plain numbers for the metrics thread (see metrics.py: it reads nothing else)."""
        readout = self.member.readout
        return {
            **self.counters.to_dict(),
            "member_id": self.member.member_id, "estimate": self.member.x, "leader": readout.leader or 0,
            "stable": int(readout.state == "stable"), "is_leader": int(readout.is_leader),
            "neighbours": len(self.member.neighbours), "duplicate_ids": len(self.member.duplicates),
            "watchers": len(self.watchers), "tick_lag_seconds": self.tick_lag_s,
            "allowed_keys": len(self.guard.ring.keys) if self.guard is not None else 0,
            "ticks": self.member.ticks,
            "injected_drops": self.faults.dropped if self.faults is not None else 0,
        }

