"""Real Member state machines on a virtual clock, over a network that misbehaves on purpose.

The daemons' logic without their I/O, driven by one seeded random generator: every member
ticks at its own period (with its own phase), every message takes its own delay (so
messages reorder), and may be lost or duplicated; links can be cut (partitions), members
crash (closing their links, as a killed process does, or silently, as a dead host), stall (a
stopped process: nothing runs, its input waits, then it resumes with its old state), restart and
change IDs. A member with a ``work_lease_ticks`` runs virtual work (``Work``) as `leader-elect run`
runs its command under its lease supervisor. Each member is a daemon's elections (core/elections.py): the
default election's Member, and any others it is given (``add``'s ``elections``), over its one set of
virtual links, as the daemon's are. The same seed gives the same run, event for event, which
is what lets a failing schedule be replayed from one number. Nothing here reads a clock,
a socket or a file: a ``sink`` given per member (the daemon's RecordingSink, for
example) sees each input and its outputs exactly as the daemon's would.
"""

from __future__ import annotations

import copy
import heapq
import random
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from ..core import defaults
from ..core.config import MemberConfig
from ..core.driver import NO_SINK, Driver
from ..core.driver import Sink as RecorderSink
from ..core.elections import Elections, WireStep
from ..core.inputs import Leave, LinkLost, Resume, SetId, Start, Tick, WorkStopped
from ..core.member import Member
from ..core.membership import Membership
from ..core.outputs import Readout
from ..core.protocol import DEFAULT_ELECTION, Message, decode, encode, encode_sends


class Sink(RecorderSink, Protocol):
    """What a member's recorder is told besides its driver's calls (record.sink.RecordingSink has this shape)."""

    def received(self, seq: int, message: Message, sender: bytes) -> None: ...
    def maybe_flush(self) -> None: ...
    def close(self) -> None: ...


@dataclass
class Network:
    """How the links behave: delay uniform in [delay_min_ms, delay_max_ms], then loss and duplication."""

    delay_min_ms: float = 0.1
    delay_max_ms: float = 1.0
    loss: float = 0.0
    duplicate: float = 0.0


NEVER = 2**63
#: The frames of a message on a virtual network where no member records and none decodes.
NOT_ENCODED: list[bytes] = []


@dataclass
class Work:
    """A `run` member's command on the virtual network (node/job.py and its supervisor, without processes):
    started when its member claims, renewed at each of its member's ticks, gone ``work_stop_ms`` after it
    is asked to stop, when its lease runs out unrenewed (a stalled member), or at once with its member."""

    endpoint: str
    generation: int
    started_ns: int
    renewed_ns: int
    lease_ns: int
    stop_at_ns: int = NEVER

    @property
    def gone_ns(self) -> int:
        return min(self.stop_at_ns, self.renewed_ns + self.lease_ns)

    def alive(self, now_ns: int) -> bool:
        return now_ns < self.gone_ns


@dataclass
class Node:
    member: Member
    tick_ns: int
    sink: Sink | None = None
    alive: bool = True
    generation: int = 0  # a restart starts a new tick chain; ticks of the old one are dropped
    readout: Readout = field(default_factory=lambda: Readout(None, "electing", False))
    routing_id: bytes = b""
    last_tick_ns: int = 0  # when its last tick was due (or, before the first, one period before it)
    elapsed: int = 1  # ticks from last_tick_ns to the next one scheduled (the member's pace, as the daemon)
    token: int = 0  # the next tick scheduled; a wake-up schedules an earlier one and drops this one
    work: Work | None = None  # its command, while one may be alive
    stalled_until_ns: int = 0  # stopped until then: its input waits
    missed_ticks: int = 0  # a stall longer than its staleness, not yet told to it (``Member.resume``)
    driver: Driver = field(init=False)  # the default election's way in: numbers, records and steps its inputs
    #: Every election of the member, the default one (``member``) first: its one door to the wire.
    elections: Elections = field(init=False)

    def __post_init__(self) -> None:
        self.driver = Driver(self.member, NO_SINK if self.sink is None else self.sink)
        config = self.member.config
        self.elections = Elections(config.endpoint, None if config.expect is None else Membership.of(config))
        self.elections.add(DEFAULT_ELECTION, self.driver, start=False)


class VirtualNet:
    """Members by endpoint; ``run_until`` advances virtual time, event by event, in a fixed order."""

    #: Hand each member what its frames decode to, as a daemon does, rather than the sender's object: slower,
    #: and the same run unless the codec loses something (tests/test_schedules.py runs schedules both ways).
    decode_on_delivery = False

    def __init__(self, seed: int, network: Network | None = None, wake_on_input: bool = False,
                 work_stop_ms: float = 0.0, on_work_start: Callable[[Work], None] | None = None,
                 count_bytes: bool = False) -> None:
        """``wake_on_input``: a message or ID change that ends a member's rest brings its tick forward to
        the next whole tick; False (the daemon's way): a resting member sleeps its whole rest unless a
        link it holds is lost. ``work_stop_ms``: how long a member's work takes to stop once asked;
        ``on_work_start``: told of each work as it starts (``works`` keeps them all); ``count_bytes``: encode
        every message and count its bytes (``bytes_sent``), as a benchmark asks."""
        self.rng = random.Random(seed)
        self.wake_on_input = wake_on_input
        self.network = network or Network()
        self.now_ns = 0
        self.nodes: dict[str, Node] = {}
        self.cut: set[frozenset[str]] = set()  # links that drop everything (a partition)
        self._queue: list[tuple[int, int, str, str, Any]] = []
        self._order = 0
        self.delivered = self.lost = self.duplicated = 0
        self.rounds = self.sent = self.bytes_sent = 0  # ticks run; messages and bytes put on the wire
        self.work_stop_ns = int(work_stop_ms * 1e6)
        self.on_work_start = on_work_start
        self.works: list[Work] = []
        self._recorded = count_bytes  # bytes to count: every message is encoded

    def clock_ns(self) -> int:
        return self.now_ns

    def copy(self) -> VirtualNet:
        """An independent copy of the network, its members and its queue at this instant (a benchmark runs
        several crashes from one rested network); the markers compared by identity stay themselves."""
        return copy.deepcopy(self, {id(NO_SINK): NO_SINK, id(NOT_ENCODED): NOT_ENCODED})

    # --- the cast ---------------------------------------------------------------

    def add(self, config: MemberConfig, seeds: tuple[str, ...] = (), tick_ms: float = 10.0,
            sink_for: Callable[[MemberConfig], Sink] | None = None,
            elections: dict[str, MemberConfig] | None = None) -> Node:
        """Start a member now (its first tick after a random phase within one period). Endpoints are
        labels (nothing is dialled) but must be valid on the wire (``tcp://``): messages are handed
        over decoded, and a recording of this run must decode them again in replay. Its ticks on the
        wire count from now, as the daemon's count from its start (``MemberConfig.tick_epoch``);
        ``sink_for`` makes its recorder from the configuration it starts with. ``elections``: the member's
        other elections, by name, with their configurations (their endpoint is ``config``'s; unrecorded)."""
        if not config.endpoint.startswith("tcp://"):
            raise ValueError(f"endpoint {config.endpoint!r}: the protocol takes tcp:// endpoints only")
        tick_ns = int(tick_ms * 1e6)
        config = replace(config, tick_epoch=self.now_ns // tick_ns)
        sink = None if sink_for is None else sink_for(config)
        node = Node(Member(config, seeds), tick_ns, sink, routing_id=self.rng.randbytes(5))
        for name, other in (elections or {}).items():
            other = replace(other, endpoint=config.endpoint, tick_epoch=config.tick_epoch)
            node.elections.add(name, Driver(Member(other, seeds)), start=False)
        previous = self.nodes.get(config.endpoint)
        node.generation = previous.generation + 1 if previous else 0
        self.nodes[config.endpoint] = node
        self._carry(node, node.elections.each(Start()))
        node.last_tick_ns = self.now_ns + self.rng.randrange(1, node.tick_ns + 1) - node.tick_ns
        self._schedule_tick(node)
        return node

    def crash(self, endpoint: str, closes_links: bool = False, heartbeats: bool = False) -> None:
        """kill -9: no BYE, nothing more from it, nothing delivered to it. ``closes_links``: a process
        that died on a host that lives on, whose kernel closes its connections: each member holding
        it as a neighbour over a link that is not cut hears of the lost link (the daemon's socket
        monitor) a network delay later. Without (a host or its network gone), staleness tells, and with
        ``heartbeats`` (as the daemons' links do) each of them hears of the lost link sooner, when its
        link's PING has gone unanswered for the timeout (``defaults.peer_heartbeat_ms`` of its own
        staleness): its first PING after the crash goes a random part of a PING interval later."""
        node = self.nodes[endpoint]
        if node.work is not None:  # its supervisor sees the end of its pipe: the command goes at once
            node.work.stop_at_ns = min(node.work.stop_at_ns, self.now_ns)
            node.work = None
        if closes_links or heartbeats:
            later = self.now_ns + int(self.network.delay_max_ms * 1e6)
            for other, peer in self.nodes.items():
                if peer.alive and endpoint in peer.elections.neighbours() and \
                        frozenset((other, endpoint)) not in self.cut:
                    if not closes_links:
                        ivl_ms, timeout_ms = defaults.peer_heartbeat_ms(peer.member.config.staleness_ticks *
                                                                        peer.tick_ns / 1e6)
                        later = self.now_ns + int((timeout_ms + self.rng.random() * ivl_ms) * 1e6)
                    self._schedule(later, "link-lost", other, endpoint)
        node.alive = False
        node.generation += 1
        if node.sink is not None:
            node.sink.close()

    def leave(self, endpoint: str) -> None:
        """A graceful stop: its work stopped (at once, here), BYE to its neighbours, then gone."""
        node = self.nodes[endpoint]
        if node.work is not None:
            node.work.stop_at_ns = min(node.work.stop_at_ns, self.now_ns)
            node.work = None
        self._carry(node, node.elections.each(Leave()))
        self.crash(endpoint)

    def stall(self, endpoint: str, for_ms: float) -> None:
        """SIGSTOP for ``for_ms``: nothing of it runs (its work's lease is not renewed), what is sent to it
        waits, and then it resumes with its old state, told of the stall first if it was longer than its
        staleness (as the daemon finds it: ``Member.resume``)."""
        node = self.nodes[endpoint]
        node.stalled_until_ns = max(node.stalled_until_ns, self.now_ns + int(for_ms * 1e6))
        missed = int(for_ms * 1e6) // node.tick_ns
        if missed > node.member.config.staleness_ticks:
            node.missed_ticks = max(node.missed_ticks, missed)

    def set_id(self, endpoint: str, new_id: int, election: str = DEFAULT_ELECTION) -> None:
        node = self.nodes[endpoint]
        self._carry(node, node.elections.one(election, SetId(new_id)))
        if self.wake_on_input:
            self._wake(node)

    def partition(self, *groups: set[str]) -> None:
        """Cut every link between members of different groups (members in no group keep their links)."""
        placed = {e: i for i, group in enumerate(groups) for e in group}
        self.cut = {frozenset((a, b)) for a in placed for b in placed if placed[a] != placed[b]}

    def heal(self) -> None:
        self.cut = set()

    def live(self) -> dict[str, Node]:
        return {e: n for e, n in self.nodes.items() if n.alive}

    # --- time ---------------------------------------------------------------------

    def run_until(self, t_ns: int, observe: Callable[[int], None] | None = None) -> None:
        """Process every event up to ``t_ns``; ``observe(now)`` after each tick of any member."""
        while self._queue and self._queue[0][0] <= t_ns:
            when, _, kind, endpoint, payload = heapq.heappop(self._queue)
            self.now_ns = when
            node = self.nodes.get(endpoint)
            if node is None or not node.alive:
                continue
            if when < node.stalled_until_ns:  # stopped: it waits, in order, for the end of the stall
                self._schedule(node.stalled_until_ns, kind, endpoint, payload)
                continue
            if node.missed_ticks:
                missed, node.missed_ticks = node.missed_ticks, 0
                self._carry(node, node.elections.each(Resume(missed)))
                self._follow_work(node)
            if kind == "tick":
                generation, token, due = payload
                if (generation, token) != (node.generation, node.token):
                    continue
                elapsed = node.elapsed
                self.rounds += 1
                if when - due > defaults.MAX_LAG_TICKS * node.tick_ns:  # the ticks skipped below, as the daemon
                    node.elections.lagged((when - due) // node.tick_ns)
                self._carry(node, node.elections.each(Tick(elapsed)))
                if node.sink is not None:
                    node.sink.maybe_flush()
                self._follow_work(node)
                # Far behind (after a stall): skip the ticks missed, as the daemon does, rather than burst.
                node.last_tick_ns = due if when - due <= defaults.MAX_LAG_TICKS * node.tick_ns else when
                node.elapsed = node.elections.pace
                self._schedule_tick(node)
                if observe is not None:
                    observe(when)
            elif kind == "link-lost":
                self._carry(node, node.elections.each(LinkLost(payload)))
                self._wake(node)
            else:
                generation, *message = payload
                if generation != node.generation:  # sent to a process of it that is gone: lost with its sockets
                    continue
                self._deliver(node, *message)
                if self.wake_on_input:
                    self._wake(node)
        self.now_ns = max(self.now_ns, t_ns)

    def _follow_work(self, node: Node) -> None:
        """After each tick, as the daemon's job: renew, start or stop its work, and once the work is gone while
        the member does not lead, tell the member (``work_stopped``)."""
        member, now = node.member, self.now_ns
        if member.config.work_lease_ticks is None:
            return
        work = node.work
        if work is not None and not work.alive(now):
            node.work = work = None
        leading = node.readout.is_leader
        if work is not None:
            if member.quorum_reason is None:  # --expect: a member in a minority renews no lease (docs/SAFETY.md)
                work.renewed_ns = now
            if not leading and work.stop_at_ns == NEVER:
                work.stop_at_ns = now + self.work_stop_ns
        elif leading:
            node.work = work = Work(member.config.endpoint, member.generation, now, now,
                                    member.config.work_lease_ticks * node.tick_ns)
            self.works.append(work)
            if self.on_work_start is not None:
                self.on_work_start(work)
        if node.work is None and member.holding and not member.readout.is_leader:
            self._carry(node, node.elections.one(DEFAULT_ELECTION, WorkStopped()))

    def _schedule_tick(self, node: Node) -> None:
        """The next tick is due ``elapsed`` ticks after the last was due; one due already (after a wake)
        runs now, and the due times stay on the member's grid, as the daemon's ``last_tick`` does."""
        node.token += 1
        due = node.last_tick_ns + node.elapsed * node.tick_ns
        self._schedule(max(due, self.now_ns), "tick", node.member.config.endpoint, (node.generation, node.token, due))

    def _wake(self, node: Node) -> None:
        """An input that ends the member's rest brings its tick forward: a lost link, as the daemon's;
        with ``wake_on_input``, any input."""
        node.elections.woken()
        elapsed = node.elections.pace
        if elapsed != node.elapsed:
            node.elapsed = elapsed
            self._schedule_tick(node)

    def _deliver(self, node: Node, sender: bytes, message: Message, frames: list[bytes]) -> None:
        """A wire message arrives: each of its elections the member is in hears its part, as in the daemon."""
        self.delivered += 1
        if self.decode_on_delivery:
            if frames is NOT_ENCODED:
                frames = encode(message)  # sent before anyone decoded: made now, the same bytes
            message = decode(frames)
        self._carry(node, node.elections.receive(message, sender))

    def _schedule(self, when: int, kind: str, endpoint: str, payload: Any) -> None:
        self._order += 1
        heapq.heappush(self._queue, (when, self._order, kind, endpoint, payload))

    def _carry(self, node: Node, step: WireStep) -> None:
        """As the daemon's ``_carry``: what the member's elections gave for one input (each through its driver:
        recorded, stepped, its Step recorded), its wire messages on the virtual wire."""
        node.readout = node.member.readout
        if step.sends:
            if self.decode_on_delivery or self._recorded:
                for endpoint, message, frames in encode_sends(step.sends):
                    self._send(node, endpoint, message, frames)
            else:  # nobody reads the frames (no decoding, no bytes counted): they are not made
                for endpoint, message in step.sends:
                    self._send(node, endpoint, message, NOT_ENCODED)

    def _send(self, sender: Node, endpoint: str, message: Message, frames: list[bytes]) -> None:
        self.sent += 1
        if frames is not NOT_ENCODED:
            self.bytes_sent += sum(len(frame) for frame in frames)
        network = self.network
        if frozenset((sender.member.config.endpoint, endpoint)) in self.cut or self.rng.random() < network.loss:
            self.lost += 1
            return
        target = self.nodes.get(endpoint)
        generation = -1 if target is None else target.generation
        copies = 2 if network.duplicate and self.rng.random() < network.duplicate else 1
        self.duplicated += copies - 1
        for _ in range(copies):
            delay = self.rng.uniform(network.delay_min_ms, network.delay_max_ms)
            self._schedule(self.now_ns + int(delay * 1e6), "deliver", endpoint,
                           (generation, sender.routing_id, message, frames))
