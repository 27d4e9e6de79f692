"""The member daemon: the pure ``Member`` driven by a timer and its sockets, and nothing more.

The whole application loop (every input a value of core/inputs.py)::

    feed Start()
    loop:  wait for input or the next tick (transport.wait)
           every message in:   a peer message -> each election's part: feed Receive(part)
                               a control request -> control.answer (SET-ID -> feed SetId(new))
           a link that closed: feed LinkLost(endpoint)
           the loop did not run for longer than the staleness: feed Resume(missed)
           the tick is due:    feed Tick(elapsed)   (elapsed: the member's pace when the last tick
                                                    was done, 1 unless it rests)
           the run command is gone while we do not lead: feed WorkStopped()
           after every input:  send step.sends, act on step.events
    on SIGTERM/SIGINT:         feed Leave() (a last ESTIMATE, BYE to every neighbour), exit 0

A daemon takes part in one or more named elections (``Elections``, core/elections.py): one Member per
election, each behind its own ``Driver`` (core/driver.py), which records its inputs before and its Steps
after, in the order they happened, in that election's own recording: what ``leader-elect replay`` feeds a
fresh Member, through a Driver too, and compares. Every wire message in goes through ``Elections.receive``,
every round through ``Elections.each(Tick)``; what comes out is one wire message per neighbour (``_carry``).
The parts around it are small and always present:
``Transport`` (sockets, heartbeats, the guard, faults), ``Control`` (requests and watchers), the
recording sink (``NullSink`` with ``--no-record``), the guard (``OpenDoor`` without ``--keys``), metrics
(``NoMetrics`` without ``--metrics-port``). The tick timer runs on ``time.monotonic``, so a jump of the wall clock
changes nothing. SIGHUP reloads the allowlist.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zmq

from ..core import defaults
from ..core.config import MemberConfig
from ..core.driver import Driver
from ..core.elections import Elections, WireStep
from ..core.inputs import Leave, LinkLost, Resume, SetId, SetSeeds, Start, Tick, WorkStopped
from ..core.member import Member
from ..core.membership import Membership
from ..core.outputs import MemberEvent
from ..core.protocol import DEFAULT_ELECTION, Farewell, ProtocolError, Reply, decode, encode_sends
from ..record.sink import NullSink, RecordingSink
from ..record.writer import Recorder
from .auth import CurveGuard, Guard, OpenDoor, Refusal
from .control import Control
from .discovery import DnsSeeds, Found
from .eventlog import EventLog
from .faults import FaultInjector
from .job import LeaderJob, NoJob
from .state import GenerationFile
from .systemd import Notifier
from .transport import Transport

if TYPE_CHECKING:  # prometheus-client is imported only by a member that serves metrics
    from .metrics import MetricsServer
    from .settings import DaemonSettings

METRICS_EVERY_TICKS = 10
VERSION_WARNING_EVERY_S = 60.0  # a version mismatch is logged at once, then at most once a minute
#: Requests whose message type is one of these never get a reply: peers do not read
#: what members send back, and answering a REPLY could start a loop (``_unanswered``).
UNANSWERED_TYPES = (b"HELLO", b"ESTIMATE", b"BYE", b"ADVERT", b"REPLY")


def _unanswered(payload: list[bytes]) -> bool:
    """What a peer sent, or claims to be a peer message: never answered, also when it is refused. An
    ESTIMATE is one frame that starts with its version tag; the others name their type in frame 1."""
    if len(payload) == 1:
        return bytes(payload[0][:3]) == b"LE/"
    return len(payload) >= 2 and bytes(payload[1]) in UNANSWERED_TYPES


def status_line(readout: Any) -> str:
    """The leader view in one line, for systemd's STATUS= (``systemctl status`` shows it)."""
    who = f"leader {readout.leader}" if readout.leader is not None else "no leader yet"
    return f"{who}, {readout.state}{' (this member leads)' if readout.is_leader else ''}"


class NoMetrics:
    """The metrics of a member run without ``--metrics-port``: nothing served."""

    def publish(self, snapshot: dict[str, Any]) -> None:
        pass

    def close(self) -> None:
        pass


class MemberDaemon:
    @classmethod
    def from_settings(cls, settings: DaemonSettings, **parts: Any) -> MemberDaemon:
        """The daemon of ``settings`` (node/settings.py: a config file, the command line or the API's dict, checked):
        the one place that turns them into a daemon. ``parts``: what the caller adds (``context``, ``quiet``,
        ``recorder_factory``, ``metrics``, ``job``, ``on_leader_change``, ``notifier``, ``discovery``; a
        ``state_dir`` of its own)."""
        parts.setdefault("state_dir", settings.state_dir)
        if settings.peers_dns is not None:
            name, port = settings.peers_dns
            parts.setdefault("discovery", DnsSeeds(name, port, settings.bind, settings.peers_dns_every_s,
                                                   settings.peers_dns_server))
        elections = [(spec.name, settings.election_config(spec)) for spec in settings.election_specs()]
        return cls(settings.config, settings.bind, settings.peers, settings.tick_ms, faults=settings.faults,
                   keys=settings.keys, log_format=settings.log_format, elections=elections,
                   run_election=settings.run_election, **parts)

    def __init__(self, config: MemberConfig, bind: str, seeds: tuple[str, ...] = (),
                 tick_ms: float = defaults.TICK_MS, context: zmq.Context | None = None, quiet: bool = False,
                 recorder_factory: Callable[[dict[str, Any]], Recorder] | None = None,
                 faults: FaultInjector | None = None, keys: str | os.PathLike | None = None,
                 log_format: str = "text", metrics: MetricsServer | None = None,
                 job: LeaderJob | None = None,
                 on_leader_change: Callable[[dict[str, Any]], None] | None = None,
                 state_dir: str | os.PathLike | None = None, notifier: Notifier | None = None,
                 discovery: DnsSeeds | None = None,
                 elections: list[tuple[str, MemberConfig]] | None = None, run_election: str | None = None) -> None:
        """``config``: the default election's (``elections`` None), else what every election shares."""
        self.state_dir = None if state_dir is None else Path(state_dir)
        chosen = elections or [(DEFAULT_ELECTION, config)]
        #: The membership's ticks count from this process's start (as each election's: ``_driver``).
        self.tick_epoch = int(time.time() * 1000.0 / tick_ms)
        expect = chosen[0][1].expect  # --expect: the daemon counts its component's members (core/membership.py)
        self.elections = Elections(bind, None if expect is None else Membership.of(
            replace(chosen[0][1], endpoint=bind, tick_epoch=self.tick_epoch)))
        self.generations: dict[str, GenerationFile] = {}  # by election (node/state.py), with a state_dir
        self.template = config
        self.tick_ms = tick_ms
        self.seeds = {s for s in seeds if s != bind}
        self.static_seeds = tuple(s for s in seeds if s != bind)  # --peer: kept whatever DNS says
        self.recorder_factory = recorder_factory
        self.notifier = notifier or Notifier()  # systemd's (node/systemd.py): silent unless it asked
        self.discovery = discovery  # --peers-dns (node/discovery.py): more seeds, looked up in a thread
        self.dns_error: str | None = None  # why the last lookup found no seeds (None once one did)
        self.neighbours: set[str] = set()  # kept from the member's events, for the transport
        self.bind = bind
        self.tick_s = tick_ms / 1000.0
        self.events_log = EventLog(chosen[0][1].member_id, log_format, quiet)
        self.tick_lag_s = 0.0
        self.late_ticks = 0
        self._overloaded_until = 0.0  # monotonic: elections only following moves rest until then (``_note_load``)
        self.overloaded_rounds = 0
        self.ticks = 0  # ticks fed to the member (each one adds one to its own count, listening or not)
        self.messages_in = 0
        self.rejects: Counter[str] = Counter()
        self.version_warned_at = -math.inf  # when the last version-mismatch warning was logged
        self.stopping = False
        self.stopping_at = 0.0
        self.reload_requested = False
        self.started_at = time.monotonic()
        self.context = context or zmq.Context.instance()
        self.context.setsockopt(zmq.LINGER, 0)
        self.faults = faults or FaultInjector()
        self.job: LeaderJob | NoJob = job or NoJob()
        self.on_leader_change = on_leader_change  # the in-process API's hook (leader_elect.api)
        self.metrics: MetricsServer | NoMetrics = metrics or NoMetrics()
        self.guard: Guard = CurveGuard(keys, bind, self.context, self._refused, self._log) if keys is not None \
            else OpenDoor()
        self.transport = Transport(bind, self.context, self.guard, self.faults, self.neighbours.__contains__,
                                   self._unkeyed, min(c.staleness_ticks for _, c in chosen) * tick_ms / 1000.0)
        self.process = f"{os.getpid()}-{time.time_ns()}"
        self.control_sink: RecordingSink = NullSink()  # control requests go to the first election's recording
        self.run_election = run_election or chosen[0][0]
        if run_election is not None and run_election not in dict(chosen):
            raise ValueError(f"run_election {run_election!r} is not one of this member's elections")
        for name, election_config in chosen:
            self.elections.add(name, self._driver(name, election_config), start=False)
        self.control = Control(self, self.transport, self._status_extras)

    # --- elections ------------------------------------------------------------

    def _driver(self, name: str, config: MemberConfig) -> Driver:
        """The member of election ``name``, behind its driver and recording."""
        # Ticks on the wire count from now, in ticks of wall-clock time, so that they continue above those of
        # any earlier process of this member, or earlier stint in this election (MemberConfig.tick_epoch).
        config = replace(config, tick_epoch=int(time.time() * 1000.0 / self.tick_ms))
        if name != self.run_election and config.work_lease_ticks is not None:
            # Only `run`'s election has a command, whose end (WorkStopped) releases a claim held under a lease:
            # in another election such a claim, taken while we led it, was never released and kept its next
            # leader waiting for good.
            config = replace(config, work_lease_ticks=None)
        if self.state_dir is not None:  # the highest fencing generation heard of, kept between processes
            kept = self.generations[name] = GenerationFile(
                self.state_dir, self.bind if name == DEFAULT_ELECTION else f"{self.bind}-{name}")
            config = replace(config, generation_floor=max(config.generation_floor, kept.load()))
        member = Member(config, tuple(dict.fromkeys((*self.static_seeds, *sorted(self.seeds)))))
        factory = self.recorder_factory
        header = {"config": config.to_dict(), "seeds": list(member.seeds), "tick_ms": self.tick_ms, "bind": self.bind,
                  "process": self.process, **({} if name == DEFAULT_ELECTION else {"election": name})}
        sink: RecordingSink = NullSink() if factory is None else RecordingSink(
            lambda extra: factory({**header, **extra}), lambda text: self._log(text, "recording", "warning"))
        if isinstance(self.control_sink, NullSink):
            self.control_sink = sink
        return Driver(member, sink)

    @property
    def member(self) -> Member:
        """The member of the first election (the default one, if we are in it): what the log and the
        top of ``status`` name."""
        return next(iter(self.elections.drivers.values())).member

    def sinks(self) -> list[RecordingSink]:
        return [driver.sink for driver in self.elections.drivers.values()]  # type: ignore[misc]

    def sink_of(self, name: str) -> RecordingSink:
        driver = self.elections.drivers.get(name)
        return self.control_sink if driver is None else driver.sink  # type: ignore[return-value]

    def join_election(self, name: str, member_id: int, relay: bool) -> None:
        """Take part in election ``name`` at run time (JOIN-ELECTION): ValueError if we cannot."""
        if name in self.elections:
            raise ValueError(f"already in election {name!r}")
        config = replace(self.template, member_id=member_id, relay=relay, advertise=None if relay else
                         self.template.advertise)
        self._carry(self.elections.add(name, self._driver(name, config)))
        self._log(f"joined election {name} as {'relay ' if relay else ''}{member_id}", "election-joined",
                  election=name, id=member_id, relay=relay)

    def leave_election(self, name: str) -> None:
        """Leave election ``name`` at run time (LEAVE-ELECTION): ValueError for the last one or the one `run`
        follows (stop the member instead)."""
        if name not in self.elections:
            raise ValueError(f"not in election {name!r}")
        if len(self.elections) == 1:
            raise ValueError("a member leaves its last election by stopping (SIGTERM)")
        if name == self.run_election and not isinstance(self.job, NoJob):
            raise ValueError(f"`run`'s command follows election {name!r}: stop the member instead")
        sink = self.elections.drivers[name].sink
        self._carry(self.elections.remove(name))
        sink.close()  # type: ignore[attr-defined]
        kept = self.generations.pop(name, None)
        if kept is not None:
            kept.close()
        if self.control_sink is sink:
            self.control_sink = self.sinks()[0]
        self.control.forget(name)
        self._log(f"left election {name}", "election-left", election=name)

    # --- main loop ------------------------------------------------------------

    def request_stop(self, *_: Any) -> None:
        if not self.stopping:
            self.stopping_at = time.monotonic()
        self.stopping = True

    def _stop_by(self) -> float:
        """When a leave stops waiting for the command (its grace and lease, and a second): job.stop then
        ends it, even if its supervisor no longer answers."""
        return self.stopping_at + self.job.grace_s + self.job.lease_s + 1.0

    def request_reload(self, *_: Any) -> None:
        self.reload_requested = True

    def run(self, install_signals: bool = True) -> int:
        """The loop, until ``request_stop`` (SIGTERM/SIGINT when ``install_signals``, which only the main
        thread may do; an application running a member in a thread calls ``request_stop`` itself)."""
        if install_signals:
            signal.signal(signal.SIGTERM, self.request_stop)
            signal.signal(signal.SIGINT, self.request_stop)
            signal.signal(signal.SIGHUP, self.request_reload)
        names = ", ".join(f"{name} {'relay ' if m.config.relay else ''}{m.member_id}" for name, m in
                          self.elections.members())
        self._log(f"up at {self.bind} (tick {self.tick_s * 1000:g} ms, seeds {list(self.static_seeds)}, "
                  f"elections: {names}{', CURVE' if self.guard.keyed else ''})", "up", bind=self.bind)
        self.metrics.publish(self.metrics_snapshot())
        self._carry(self.elections.each(Start()))
        if self.discovery is not None:
            self.discovery.start()
        last_tick = time.monotonic()  # when the last tick was due
        elapsed = 1  # ticks from last_tick to the next one: the elections' pace when it was due
        self._loop_at = time.monotonic()
        stall_s = min(m.config.staleness_ticks for _, m in self.elections.members()) * self.tick_s
        elections = self.elections
        try:
            while not self.stopping or (self.job.busy and time.monotonic() < self._stop_by()):
                # leaving: the command stops first, its lease renewed meanwhile (job.stop ends what is left)
                # Resting, it sleeps the whole rest: waking for each message cost a third more CPU
                # at rest, and bought little (docs/OPERATIONS.md, "Rest"). A lost link ends it.
                next_tick = last_tick + elapsed * self.tick_s
                ping = self.notifier.next_ping()  # the watchdog's ping is due even in a long rest
                ready = self.transport.wait(next_tick if ping is None else min(next_tick, ping))
                now = time.monotonic()
                self.notifier.ping(now)
                if now - self._loop_at > stall_s:  # we did not run: what we believe may be that old
                    self._resume(now - self._loop_at, now)
                self._loop_at = now
                if ready:
                    for frames, user in self.transport.drain():
                        self._handle(frames, user)
                lost = self.transport.take_lost()
                for endpoint in lost:  # after what the neighbour sent before it went
                    self._carry(elections.each(LinkLost(endpoint)))
                now = time.monotonic()
                if lost or elections.claims_moved:  # a handover waits for claim news at every hop
                    elections.woken()
                    elapsed = elections.pace
                    next_tick = last_tick + elapsed * self.tick_s
                self._reload_keys(now)
                self.transport.send_due(now)
                if now >= next_tick:
                    self.tick_lag_s = now - next_tick
                    self._note_load(now)
                    if now - next_tick > defaults.MAX_LAG_TICKS * self.tick_s:  # the ticks skipped below
                        elections.lagged(int((now - next_tick) / self.tick_s))
                    self._carry(elections.each(Tick(elapsed)))
                    self.ticks += 1
                    if self.notifier.enabled:
                        self.notifier.update(status_line(self.member.readout))
                    if self.discovery is not None:
                        for found in self.discovery.take():
                            self._discovered(found)
                    self._follow_job(now)
                    self.control.due(now)
                    if self.ticks % METRICS_EVERY_TICKS == 0:
                        self.metrics.publish(self.metrics_snapshot())
                    for sink in self.sinks():
                        sink.maybe_flush()
                    last_tick = next_tick
                    elapsed = elections.pace
                    if now - last_tick > defaults.MAX_LAG_TICKS * self.tick_s:  # far behind: skip, do not burst
                        self.late_ticks += 1
                        last_tick = now
            self.notifier.stopping()
            step = self._carry(elections.each(Leave()))
            byes = sum(1 for _, message in step.sends if type(message) is Farewell)  # rules 8: a last ESTIMATE first
            self._log(f"leaving: BYE to {byes} neighbour(s)", "leaving")
            self.transport.linger_for_bye()
        finally:
            code = self.job.stop(renew=self.elections.member(self.run_election).quorum_reason is None)
            self.close()
        return code

    def _note_load(self, now: float) -> None:
        """A tick that ran OVERLOAD_LAG_TICKS late (its process waited for a CPU) makes the daemon overloaded
        for OVERLOAD_HOLD_S: its elections that only follow moving estimates run at their rest meanwhile
        (``Elections.overloaded``), and the CPU goes to those that elect. Held, not decided round by round:
        the load they shed would otherwise end it at once, and bring them back to the same starvation."""
        if self.tick_lag_s > defaults.OVERLOAD_LAG_TICKS * self.tick_s:
            self._overloaded_until = now + defaults.OVERLOAD_HOLD_S
        overloaded = self.elections.overloaded = now < self._overloaded_until
        self.overloaded_rounds += overloaded

    def _keep_generation(self, name: str, member: Member) -> None:
        """Kept before anything acts on it: written now, durable soon after, and the job starts a command only
        once its generation is durable (``_follow_job``; node/state.py)."""
        kept = self.generations[name]
        if kept.error is not None:
            self._log(f"{kept.error}: a power loss of every host at once could then issue a lower token", "state",
                      "warning")
            kept.error = None
        try:
            kept.save(member.generation_seen)
        except OSError as error:
            self._log(f"cannot keep generation {member.generation_seen} in {kept.path}: {error}; a restart of "
                      "every member at once could then issue a lower token", "state", "warning")
            kept.saved = kept.durable = member.generation_seen  # said once; the command need not wait for it

    def _follow_job(self, now: float) -> None:
        """The job follows the claim in its election (not while we are leaving); once its command is gone and we
        do not lead, the member releases the claim, which lets the next leader start its own (``leave``
        releases it when we leave)."""
        if isinstance(self.job, NoJob):
            return
        name = self.run_election
        member = self.elections.member(name)
        kept = self.generations.get(name)
        durable = kept is None or kept.durable >= member.generation
        # --expect: a member in a minority renews no lease, so its command is gone within it (docs/SAFETY.md)
        self.job.follow(member.readout.is_leader and not self.stopping and durable, member.member_id,
                        member.generation, now, renew=member.quorum_reason is None)
        if member.holding and not self.job.busy and member.config.work_lease_ticks is not None and \
                not member.readout.is_leader:
            self._carry(self.elections.one(name, WorkStopped()))

    def _resume(self, gap_s: float, now: float) -> None:
        missed = max(1, int(gap_s / self.tick_s))
        self._log(f"the loop did not run for {gap_s * 1000:.0f} ms (stopped, swapped or starved): claiming nothing "
                  "until the readout is confirmed again", "resumed", "warning", missed_ticks=missed)
        self._carry(self.elections.each(Resume(missed)))
        if not isinstance(self.job, NoJob):
            member = self.elections.member(self.run_election)
            self.job.follow(False, member.member_id, member.generation, now, renew=member.quorum_reason is None)

    def _discovered(self, found: Found) -> None:
        """What a DNS lookup found: the seeds are ours (with the --peer ones), or say why there are none."""
        discovery = self.discovery
        assert discovery is not None
        name = discovery.name
        self.dns_error = found.error
        if found.seeds is None:
            self._log(f"peers-dns: {found.error}; trying again every {discovery.every_s:g} s, keeping the "
                      f"{len(self.seeds)} seed(s) known", "peers-dns-failed", "warning", name=name)
            return
        self._log(f"peers-dns {name}: {list(found.seeds)}", "peers-dns", name=name, seeds=list(found.seeds))
        before = self.seeds
        seeds = tuple(dict.fromkeys((*self.static_seeds, *found.seeds)))
        self._carry(self.elections.each(SetSeeds(seeds)))
        self.seeds = set(self.member.seeds)
        for endpoint in before - self.seeds - self.neighbours:  # no longer a seed nor a neighbour: hang up
            self.transport.forget(endpoint)

    def close(self) -> None:
        if self.discovery is not None:
            self.discovery.close()
        self.transport.close()
        for kept in self.generations.values():
            kept.close()
        self.metrics.close()
        self.metrics = NoMetrics()
        self.notifier.close()
        for driver in self.elections.drivers.values():
            driver.sink.close()  # type: ignore[attr-defined]
            driver.sink = NullSink()
        self.control_sink = NullSink()

    def _reload_keys(self, now: float) -> None:
        for endpoint in self.transport.reload_keys(now, force=self.reload_requested):
            self._log(f"closed the connection to {endpoint}: its key is no longer on the allowlist")
        self.reload_requested = False

    # --- input ----------------------------------------------------------------

    def _handle(self, frames: list[bytes], user: bytes | None) -> None:
        if len(frames) >= 2 and frames[1] == b"":
            envelope, payload = frames[:2], frames[2:]  # REQ client
        else:
            envelope, payload = frames[:1], frames[1:]  # DEALER peer or client
        try:
            message = decode(payload)
        except ProtocolError as error:
            self._reject(error.reason, str(error), payload)
            if not _unanswered(payload):
                self.control.refuse(envelope, error.reason, error.detail)
            return
        if isinstance(message, Reply):
            self._reject("unexpected-reply", "a REPLY sent to a member")
            return
        refusal = self.guard.check_peer(user, message.endpoint) if message.peer else \
            self.guard.check_control(user, message.type)  # type: ignore[attr-defined]
        if refusal is not None:
            self._reject(refusal.reason, refusal.detail, payload)
            if not message.peer:
                self.control.refuse(envelope, refusal.reason, refusal.detail)
            return
        self.messages_in += 1
        if message.peer:
            self._carry(self.elections.receive(message, envelope[0]))
        else:
            self.control.answer(envelope, message)
            self.transport.request_served()

    def _reject(self, reason: str, detail: str, frames: list[bytes] = ()) -> None:  # type: ignore[assignment]
        self.rejects[reason] += 1
        self.control_sink.rejected(reason, detail, frames)
        total = sum(self.rejects.values())
        if total <= 10 or total % 1000 == 0:
            self._log(f"rejected input ({reason}): {detail[:120]} [{total} rejects so far]", "reject", "warning",
                      reason=reason, rejects_total=total)
        now = time.monotonic()
        if reason == "version" and now - self.version_warned_at >= VERSION_WARNING_EVERY_S:
            # Members of two versions do not hear each other: each side may elect its own leader.
            self.version_warned_at = now
            self._log(f"a member or client of another protocol version is sending to us ({detail[:40]}); members "
                      "of different versions do not hear each other, so each side may elect its own leader: "
                      f"upgrade every member at once (docs/OPERATIONS.md, Deploy) [{self.rejects[reason]} so far]",
                      "version-mismatch", "warning", rejects_version=self.rejects[reason])

    def _refused(self, refusal: Refusal) -> None:
        self._reject(refusal.reason, refusal.detail)

    # --- the one door into the state machine -------------------------------------

    def set_id(self, name: str, new_id: int) -> None:
        """SET-ID in election ``name`` (control, step-down): through the elections' door, recorded."""
        self._carry(self.elections.one(name, SetId(new_id)))

    def _carry(self, step: WireStep) -> WireStep:
        """What the elections gave for one input, carried out: the generations kept, the wire messages sent, each
        election's events acted on."""
        generations = self.generations
        if generations:
            for name, _ in step.steps:
                member = self.elections.member(name) if name in self.elections else None
                if member is not None and member.generation_seen > generations[name].saved:
                    self._keep_generation(name, member)
        for endpoint, _, frames in encode_sends(step.sends):
            self.transport.send_peer(endpoint, frames)
        for name, election_step in step.steps:
            for event in election_step.events:
                self._on_event(name, event)
        return step

    def _on_event(self, name: str, event: MemberEvent) -> None:
        endpoint = event.data.get("endpoint")
        if event.kind == "neighbour-joined":
            self.neighbours.add(endpoint)
        if event.kind in ("neighbour-left", "neighbour-lost", "neighbour-expired") and \
                not any(endpoint in member.neighbours for _, member in self.elections.members()):
            self.neighbours.discard(endpoint)  # a neighbour in no election any more
            if endpoint not in self.seeds:
                self.transport.forget(endpoint)
        where = {} if name == DEFAULT_ELECTION else {"election": name}
        if event.kind == "duplicate-id":
            self._log(f"neighbour {endpoint} has our id {event.data['id']}{' in ' + name if where else ''}: "
                      "two members claim one ID; see docs/OPERATIONS.md", "duplicate-id-warning", "warning",
                      **event.data, **where)
        if event.kind in ("leader-changed", "leader-value") and name in self.elections:
            view = {**self.leader_view(name), **event.data}
            self.control.push(name, Reply(event.kind, view))
            if event.kind == "leader-changed" and self.on_leader_change is not None:
                self.on_leader_change(view)
        self._log(f"{f'[{name}] ' if where else ''}{event.kind} {json.dumps(event.data, sort_keys=True)}", event.kind,
                  **event.data, **where)

    # --- what the edge shows ---------------------------------------------------------

    def leader_view(self, name: str) -> dict[str, Any]:
        """What LEADER? answers for election ``name``."""
        member = self.elections.member(name)
        return {"election": name, **member.leader_view(), "relay": member.config.relay}

    def _unkeyed(self, endpoint: str) -> None:
        self._log(f"cannot reach {endpoint}: no key on the allowlist is the key of that endpoint")

    def _log(self, text: str, event: str = "log", level: str = "info", **fields: Any) -> None:
        if self.elections.drivers:
            self.events_log.member_id = self.member.member_id  # IDs change at run time
        self.events_log.write(text, event, level, **fields)

    def counters(self) -> dict[str, Any]:
        sinks = self.sinks()
        return {"messages_in": self.messages_in, "messages_out": self.transport.messages_out,
                "send_drops": self.transport.send_drops, "control_requests": self.control.requests,
                "late_ticks": self.late_ticks, "overloaded_rounds": self.overloaded_rounds,
                "rejects": dict(self.rejects),
                "rejects_total": sum(self.rejects.values()), "records_lost": sum(s.records_lost for s in sinks),
                "log_files_removed": sum(s.files_removed for s in sinks),
                "other_elections": self.elections.unknown}

    def recording_state(self) -> str:
        states = {sink.state for sink in self.sinks()}
        return "paused" if "paused" in states else states.pop() if states else "off"

    def _status_extras(self) -> dict[str, Any]:
        dns = self.discovery
        membership = self.elections.membership
        return {"endpoint": self.bind, "tick_ms": self.tick_s * 1000.0, "recording": self.recording_state(),
                "overloaded": self.elections.overloaded,
                **({} if membership is None else {"membership": membership.view()}),
                "counters": {**self.counters(), "injected_drops": self.faults.dropped},
                "uptime_s": time.monotonic() - self.started_at, "seeds": sorted(self.member.seeds),
                "peers_dns": None if dns is None else {"name": dns.name, "every_s": dns.every_s,
                                                       "lookups": dns.lookups, "error": self.dns_error}}

    def status(self) -> dict[str, Any]:
        return self.control.status()

    def metrics_snapshot(self) -> dict[str, Any]:
        """Plain numbers for the metrics thread (see metrics.py: it reads nothing else): the daemon's, and each
        election's under ``elections``."""
        elections = {}
        for name, member in self.elections.members():
            view = member.leader_view()
            elections[name] = {
                "member_id": view["member"], "estimate": view["estimate"], "leader": view["leader"] or 0,
                "stable": int(view["state"] == "stable"), "is_leader": int(view["is_leader"]),
                "neighbours": len(member.neighbours), "duplicate_ids": len(member.duplicates),
                "pace_ticks": member.pace, "generation": view["generation"] or 0,
                "claim_waiting": len(member.waiting_for), "leader_value": view["leader_value"],
                "relay": int(member.config.relay), "quorum": view.get("quorum"),
            }
        membership = self.elections.membership
        quorum = {} if membership is None else {
            "quorum_members": self.elections.counted or 0, "quorum_expect": membership.expect,
            "quorum_refused": membership.refused,
            "quorum_majority": int(self.member.quorum_reason is None)}
        return {
            **self.counters(),
            "elections": elections,
            "watchers": len(self.control.watchers), "tick_lag_seconds": self.tick_lag_s,
            "allowed_keys": self.guard.allowed_keys,
            "ticks": self.member.ticks,  # the ticks run (a resting round runs several): its elections share them
            "injected_drops": self.faults.dropped, "recording_paused": int(self.recording_state() == "paused"),
            **quorum,
        }
