"""The member state machine: sans-I/O, deterministic, replayable.

One way in: ``step(input)``, an input value of core/inputs.py, fed by the one ``Driver``
(core/driver.py); it returns one ``Step`` (core/outputs.py: the output contract). Time is the member's
own tick count: the same inputs in the same order give the same Steps, bit for bit. The rules, each
written once (why: docs/OPERATIONS.md, docs/PROTOCOL.md, docs/SAFETY.md), by the current revision
(core/rules.py has every revision as named switches, ``self.rules``, and what each changed):

0. Time is the member's tick count: ``Tick(elapsed)`` advances it by ``elapsed`` (1, or more while
   the member rests, ``pace``); every timer counts ticks.
1. Neighbours are keyed by endpoint: added by a HELLO or a first ESTIMATE, dropped by a BYE, a
   lost link or after ``staleness_ticks`` without a message. The last ESTIMATE to arrive is a
   neighbour's estimate, whatever its ``tick``.                   (``receive``, ``link_lost``)
2. Each tick runs the paper's law on the latest estimates, k = kappa / |N_i|, h from the
   excitation's ``h(t, x, previous)``.                                          (``tick``)
3. Quiet join: without an initial estimate, a member sends no ESTIMATE until it hears one
   (or ``listen_ticks`` pass), starts from the lowest heard clipped into [mu, M_i], and says
   HELLO to its neighbours meanwhile.                                (``_listen``, ``_start_from``)
4. Readout, from the news every ESTIMATE carries (core/news.py): ``stable`` on the lowest ID known to
   sit at its ID once no estimate known is at or below the ID under it; not before
   ``staleness_ticks`` rounds after the quiet join or an ID change; alone, only after
   ``isolation_ticks`` of silence unless it already led.
5. Fencing (core/fencing.py; docs/SAFETY.md, "Never two at once"): the stable leader claims
   (``is_leader``) only once no other claim is believed, under a generation above every one heard
   of; a ``run`` member's claim lasts until its work has stopped (``WorkStopped``), anyone else's
   until it stops leading; after ``Resume(missed)``, a stall longer than the staleness, it claims
   nothing until the readout is confirmed again from fresh news.
"""


from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

from . import defaults, law
from .config import MemberConfig
from .fencing import Fencing, HeldClaim
from .inputs import Input, Leave, LinkLost, Quorum, Receive, Resume, SetId, SetSeeds, Start, Tick, WorkStopped
from .news import NEWS_BELIEF_PERIODS, NOTHING_KNOWN, Known, News, NewsReadout
from .outputs import NO_LEADER, STABLE, MemberEvent, Step, TickRecord
from .protocol import Advert, Bye, Estimate, EstimateV1, Hello, Message
from .rules import rules_of

#: An advertised value not refreshed for this many hello periods is forgotten.
ADVERT_TTL = 3


@dataclass
class Neighbour:
    id: int
    x: float | None
    last_heard: int
    since: int  # from which tick a gap in its ticks is lost messages: when it joined or last said HELLO
    tick: int = 0  # its tick as of its last ESTIMATE


def woken_elapsed(pace: int, scheduled: int) -> int:
    """The ``elapsed`` of the next tick once an input has come in: ``scheduled``, unless that input ended
    a rest (``pace`` fell below it); then 1, the next round one tick after the last, and the caller
    runs the ticks already due at once, as after any lateness. So the ticks a neighbour hears still
    step by 1 or the rest, which a lost message would not (``receive``). The daemon wakes so for a
    lost link; the virtual network for the same and, if asked, for any input."""
    return scheduled if pace >= scheduled else 1


def _reason_of(counted: int, expect: int | None) -> str | None:
    """``--expect``: why a member whose daemon counts ``counted`` names no leader (``minority: K of N``, or
    ``over: K of N``, more members than expected: a second majority could form), or None: it may."""
    if expect is None:
        return None
    if counted > expect:
        return f"over: {counted} of {expect}"
    return None if counted > expect // 2 else f"minority: {counted} of {expect}"


class Member(NewsReadout, Fencing):
    """One member of the election: its state, its inputs (``step``) and its views. The news tables and the
    readout (core/news.py) and the claims (core/fencing.py) are parts of it kept in rooms of their own."""

    def __init__(self, config: MemberConfig, seeds: tuple[str, ...] = ()) -> None:
        self.config = config
        self.member_id = config.member_id
        self.seeds = tuple(s for s in seeds if s != config.endpoint)
        self.x = config.ceiling if config.initial_estimate is None else float(config.initial_estimate)
        self.ticks = 0
        self.neighbours: dict[str, Neighbour] = {}
        self._history: deque[tuple[float, int, float]] = deque(maxlen=config.window)
        self.readout = NO_LEADER
        self._last_k = config.kappa  # the gain of the last tick that ran the law (status shows it)
        self.duplicates: set[str] = set()
        self._previous_x = self.x  # the estimate one tick ago: what adaptive excitations read
        #: True while joining quietly (module docstring): no ESTIMATE sent, initial state not chosen yet.
        self.listening = config.initial_estimate is None and config.listen_ticks > 0
        self._last_heard_anyone = 0  # rules 2: the tick of the last message heard (or of the start)
        self._adverts: dict[int, tuple[str, int]] = {}  # advertiser's ID -> (value, tick heard)
        self._shown_value: str | None = None  # the leader's value as last reported (leader-value events)
        #: Rules 3: news by the member it is about (``News``); the period of news new to us is a rest, the
        #: slowest it flows.
        self._lows: dict[int, News] = {}
        self._ceilings: dict[int, News] = {}  # the value: 1.0 at its ID, else 0.0
        #: At most the oldest "heard at" in the news tables: noting news only ever sets it to now, so the
        #: tables need a pass to forget old news only once the forgetting horizon passes this.
        self._news_noted_since = 0
        #: Rules 3: what we know (``_within_reach``), sent with every ESTIMATE.
        self._known: Known = NOTHING_KNOWN
        self._confirmations = 0  # consecutive ticks that confirmed _last_confirmed
        self._last_confirmed: int | None = None
        self._calm = 0  # consecutive calm rounds (``pace``)
        self._shaken_at = 0  # our tick at the last step with an event, or claim news (``following``)
        self._stirred = False  # something arrived since the last tick that ends a rest
        self._awake_until = 0  # no rest before this tick: messages were lost lately (``pace``)
        #: Rules 7: the news we last put in our ``low`` slot, by the member it is about: (value, our tick).
        self._told: dict[int, tuple[float, int]] = {}
        self._clock_before = 0  # our tick count before the current tick advanced it (``_due``)
        #: Rules 8: claims by the member they are about: (tick, hops, our tick when it last advanced,
        #: generation, hold); the highest generation heard of; our own claim.
        self._claims: dict[int, HeldClaim] = {}
        self.generation_seen = config.generation_floor
        self.holding = False  # our claim is held: we lead, or our work has not stopped yet
        self.generation = 0  # the generation of our latest claim (0: never claimed)
        #: A generation of another member's claim as high as ours, or a higher one heard of, while we hold (two
        #: sides of a partition each claimed, and a store may have taken the higher token): we yield the claim
        #: (our work stops) and claim again through the gate, under a generation above both.
        self._rivalled = False
        self._released_at: int | None = None  # our tick when we released: announced for a while after
        self.waiting_for: tuple[int, ...] = ()  # the stable leader, but other claims are still believed
        #: A claim was taken or released since our last round: a caller that rests should not wait out the
        #: rest (a handover waits for the news at every hop). The rules never read it.
        self.claims_moved = False
        #: Rules 8: a claim is believed whose member is not the leader we read (a handover under way), or we
        #: wait for one: no rest, so that its release crosses each hop in a round, not a rest (``pace``).
        self._handing_over = False
        #: ``--expect`` (docs/SAFETY.md, "Partition-safe when asked"): the members our daemon counts (``quorum``),
        #: and our tick since which we could have claimed but for the wait of ``quorum_wait_ticks``.
        self.members_counted = 0
        self._quorum_from: int | None = None
        self._configure(config)
        self._quorum_reason = _reason_of(0, config.expect)  # ``quorum_reason``, kept as the count comes in

    def _configure(self, config: MemberConfig) -> None:
        """Take ``config`` (at the start, and again after an ID change) and what the rules derive from it,
        once: the hot paths read these on every message and round."""
        self.config = config
        self.rules = rules_of(config.rules)  # the revision's switches, read by name (core/rules.py)
        self._rest = config.rest
        self._stable_after = self._rounds_before_stable()
        #: ``_belief`` of every period from 0 to the first for which it is the staleness: looked up, not
        #: computed, for each piece of news noted.
        self._beliefs = [self._belief(period) for period in range(config.staleness_ticks // NEWS_BELIEF_PERIODS + 1)]

    # --- inputs ---------------------------------------------------------------

    def step(self, value: Input) -> Step:
        """The one way in: an input (core/inputs.py) through the rules; its Step. Callers go through a
        ``Driver`` (core/driver.py), which records both; the handlers below are what each input runs."""
        kind = type(value)  # input classes are final: one lookup per branch, the two common first
        if kind is Tick:
            return self.tick(value.elapsed)  # type: ignore[union-attr]
        if kind is Receive:
            return self.receive(value.message)  # type: ignore[union-attr]
        if kind is LinkLost:
            return self.link_lost(value.endpoint)  # type: ignore[union-attr]
        if kind is Start:
            return self.start()
        if kind is SetId:
            return self.set_id(value.new_id)  # type: ignore[union-attr]
        if kind is Leave:
            return self.leave()
        if kind is Resume:
            return self.resume(value.missed_ticks)  # type: ignore[union-attr]
        if kind is WorkStopped:
            return self.work_stopped()
        if kind is SetSeeds:
            return self.set_seeds(value.seeds)  # type: ignore[union-attr]
        if kind is Quorum:
            return self.quorum(value.members)  # type: ignore[union-attr]
        raise TypeError(f"not a member input: {value!r}")

    def start(self) -> Step:
        """Say hello to the seed peers we were given."""
        return self._done(Step(sends=[(seed, self._hello(reply=True)) for seed in self.seeds]))

    def receive(self, message: Message) -> Step:
        """A decoded peer message. Returns replies and events; ignores our own echo."""
        step = Step()
        if not message.peer:
            raise ValueError(f"{type(message).__name__} is not a peer message")
        endpoint = message.endpoint  # type: ignore[attr-defined]
        if endpoint == self.config.endpoint:
            return self._done(step)
        if type(message) is Bye:
            self.duplicates.discard(endpoint)
            if self.neighbours.pop(endpoint, None) is not None:
                self._stirred = True
                step.events.append(MemberEvent("neighbour-left", {"endpoint": endpoint, "id": message.id}))
            return self._done(step)
        known = self.neighbours.get(endpoint)
        self._last_heard_anyone = self.ticks
        kind = type(message)  # message classes are final: one lookup instead of an isinstance per branch
        if known is None:
            known = self.neighbours[endpoint] = Neighbour(message.id, None, self.ticks, self.ticks)  # type: ignore[attr-defined]
            self._stirred = True
            step.events.append(MemberEvent("neighbour-joined", {"endpoint": endpoint, "id": message.id}))  # type: ignore[attr-defined]
            # A HELLO back (not to a HELLO that is a reply itself): our estimates to it start (again) now, and
            # one we had dropped must not take the ticks we sent it none of for lost messages (rules 10).
            if kind is Hello and message.reply or kind is not Hello and self.rules.greetings:  # type: ignore[attr-defined]
                step.sends.append((endpoint, self._hello(reply=False)))
        elif kind is Hello and self.rules.greetings:
            known.since = self.ticks  # it (re)started its estimates to us: what it did not send before is not lost
        known.last_heard = self.ticks
        known.id = message.id  # type: ignore[attr-defined]
        if known.id == self.member_id or self.duplicates:
            step.events.extend(self._check_duplicate(endpoint, known.id))
        if (kind is Estimate or kind is EstimateV1) and \
                (known.x is None or abs(message.x - known.x) > defaults.REST_WAKE_MOVE):  # type: ignore[attr-defined]
            self._stirred = True
        if kind is Estimate:
            # Steps by neither 1 nor the rest: lost messages. Not while the neighbour is new: a restarted
            # member first gets what its neighbours queued for its old process.
            if known.tick and message.tick - known.tick not in (1, self._rest) and \
                    self.ticks - known.since > self.config.staleness_ticks:
                self._awake_until = self.ticks + defaults.REST_AFTER_LOSS_TICKS
            known.x = message.x
            known.tick = message.tick
            rules = self.rules
            if rules.direct_news:
                self._hear_directly(message)
            if rules.news:
                self._hear_news(message)
            if rules.fencing and (message.claims or message.generation > self.generation_seen):
                self._hear_claims(message)  # else nothing new: most relays' estimates between claim news
        elif kind is EstimateV1:
            known.x = message.x  # type: ignore[attr-defined]
        if kind is Advert and message.origin != self.member_id:  # type: ignore[attr-defined]
            self._adverts[message.origin] = (message.value, self.ticks)
            step.events.extend(self._update_value())
        return self._done(step)

    def _check_duplicate(self, endpoint: str, neighbour_id: int) -> list[MemberEvent]:
        """Two members with one ID break the election's premise: report it once per neighbour."""
        if neighbour_id != self.member_id:
            self.duplicates.discard(endpoint)
            return []
        if endpoint in self.duplicates:
            return []
        self.duplicates.add(endpoint)
        return [MemberEvent("duplicate-id", {"endpoint": endpoint, "id": neighbour_id})]

    def tick(self, elapsed: int = 1) -> Step:
        """One round, ``elapsed`` ticks after the last one (1, or ``pace`` when resting): expire silent
        neighbours, update x by the law, read out, broadcast. Every timer counts ticks, not rounds."""
        if type(elapsed) is not int or elapsed < 1:  # a plain int >= 1 passes in one test; the rest, the full check
            if isinstance(elapsed, bool) or not isinstance(elapsed, int) or elapsed < 1:
                raise ValueError(f"elapsed must be an integer >= 1, got {elapsed!r}")
        config, neighbours = self.config, self.neighbours
        self._clock_before = self.ticks
        self.ticks += elapsed - 1
        self.claims_moved = False
        step = Step()
        order = sorted(neighbours)  # every send and every record lists the neighbours in this order
        oldest = self.ticks - config.staleness_ticks
        if oldest > min([n.last_heard for n in neighbours.values()], default=oldest):
            for endpoint in order:
                neighbour = neighbours[endpoint]
                if neighbour.last_heard < oldest:
                    del neighbours[endpoint]
                    step.events.append(MemberEvent("neighbour-expired", {"endpoint": endpoint, "id": neighbour.id}))
            order = [endpoint for endpoint in order if endpoint in neighbours]
        heard = tuple([(endpoint, x) for endpoint in order if (x := neighbours[endpoint].x) is not None])
        if self.listening:
            if heard:
                self._start_from(min(x for _, x in heard))
            elif self.ticks >= config.listen_ticks:
                self.listening = False  # nobody to learn from: start at M_i, as the paper's members do
            else:
                return self._listen(step.events, order)
        expired = bool(step.events)
        k = config.kappa / len(heard) if heard else config.kappa
        before = self.x
        h = config.excitation.h(self.ticks, before, self._previous_x)
        self._previous_x = before
        M = config.ceiling
        self.x = x = law.excited_update(before, [x for _, x in heard], M, config.mu, k, h)
        step.tick = TickRecord(self.ticks, before, x, M, config.mu, k, h, heard)
        self._last_k = k
        self._history.append((x, defaults.candidate(x), h))
        self.ticks += 1
        rules = self.rules
        if rules.news:
            self._known = self._within_reach()
        step.events.extend(self._update_readout())
        if rules.fencing:
            self._handing_over = self._handover_under_way()
        calm = not expired and not self._stirred and abs(x - before) <= defaults.REST_MOVE and \
            self.readout.state == STABLE
        self._calm = self._calm + 1 if calm else 0
        self._stirred = False
        if rules.news:
            estimate: Message = Estimate.of(self.member_id, config.endpoint, config.tick_epoch + self.ticks, x,
                                            *self._news())
            if rules.fencing:
                estimate = estimate.fenced(self.generation_seen, self._claims_to_relay())
            if config.relay:
                estimate = estimate.relayed()  # type: ignore[attr-defined]
        else:
            estimate = EstimateV1(self.member_id, config.endpoint, self.ticks, x)
        step.sends = [(endpoint, estimate) for endpoint in order]
        if self._due(config.hello_every):
            step.sends += self._hellos_due()
            step.sends += self._adverts_due()
        step.events.extend(self._update_value())
        return self._done(step)

    def _adverts_due(self) -> list[tuple[str, Message]]:
        """Every ``hello_every`` ticks, to every neighbour: our own value if we are the stable leader, else
        the value of the member we read as the stable leader, if we heard it lately (relayed hop by hop)."""
        if not self._due(self.config.hello_every) or self.readout.state != STABLE:
            return []
        leader = self.readout.leader
        value = self.leader_value()
        if leader is None or value is None:
            return []
        advert = Advert(self.member_id, self.config.endpoint, leader, value)
        return [(endpoint, advert) for endpoint in sorted(self.neighbours)]

    def leader_value(self) -> str | None:
        """The stable leader's advertised value: ours while we lead, else the one heard from it (via
        neighbours) within ADVERT_TTL hello periods; never another member's value."""
        leader = self.readout.leader
        if self.readout.state != STABLE or leader is None:
            return None
        if leader == self.member_id:
            return self.config.advertise if self.readout.is_leader else None
        heard = self._adverts.get(leader)
        if heard is None or self.ticks - heard[1] > ADVERT_TTL * self.config.hello_every:
            return None
        return heard[0]

    def _update_value(self) -> list[MemberEvent]:
        value = self.leader_value()
        if value == self._shown_value:
            return []
        self._shown_value = value
        return [MemberEvent("leader-value", {"leader": self.readout.leader, "value": value})]

    def _hellos_due(self) -> list[tuple[str, Message]]:
        """Every ``hello_every`` ticks: HELLO to the seeds that are not (or no longer) neighbours."""
        if not self._due(self.config.hello_every):
            return []
        return [(s, self._hello(reply=True)) for s in self.seeds if s not in self.neighbours]

    def _due(self, every: int) -> bool:
        """True on the tick that reaches a multiple of ``every`` (or passed one while resting)."""
        return self.ticks // every != self._clock_before // every

    @property
    def pace(self) -> int:
        """Ticks until the next round is wanted: 1, or ``config.rest`` once REST_CALM_ROUNDS rounds in a
        row were calm (the estimate moved by at most REST_MOVE, nothing joined, left or moved a
        neighbour's estimate, the readout stable) and no message was lost lately (a neighbour's
        ticks stepping by neither 1 nor its rest, REST_AFTER_LOSS_TICKS). Only 1 or the rest, so that
        such a step is a loss. A hint to the caller, which passes what it waited as
        ``tick(elapsed)``: the rules never read it, so replay does not need it. Failure detection is
        late by at most a rest less one tick (a resting member checks expiry at its rounds)."""
        return 1 if self.awake_for is not None else self.config.rest

    @property
    def awake_for(self) -> str | None:
        """Why the member may not rest (``pace``), as ``status`` shows it; None: it rests."""
        if self.listening:
            return "joining"
        if self._handing_over:
            return "handover"
        if self.ticks < self._awake_until:
            return "lost-messages"
        if self._stirred or self._calm < defaults.REST_CALM_ROUNDS:
            return "settling"
        return None

    @property
    def following(self) -> bool:
        """Awake only to follow estimates that move (``awake_for`` settling), with its stable leader's news
        advanced within a rest and nothing else happened for REST_CALM_ROUNDS ticks (no event: nothing
        joined, left or expired, no readout or claim changed): what a daemon lets run at its rest while it is
        overloaded or holds several elections (``Elections._pace_of``; docs/OPERATIONS.md, "Rest"). A
        leader that died stops its news, so an election that must elect again is not one of these after a
        rest. A hint, as ``pace`` is: the rules never read it."""
        if self.awake_for != "settling" or self.readout.state != STABLE or \
                self.ticks - self._shaken_at < defaults.REST_CALM_ROUNDS:
            return False
        leader = self.readout.leader
        if leader == self.member_id:
            return True
        news = None if leader is None else self._ceilings.get(leader)
        return news is not None and news.value == 1.0 and self.ticks - news.heard_at <= self._rest

    def _start_from(self, lowest_heard: float) -> None:
        """End the quiet join: the initial state is the lowest estimate heard, within [mu, M_i]."""
        self.listening = False
        self.x = self._previous_x = law.clip(lowest_heard, self.config.mu, self.config.ceiling)
        self._history.clear()

    def _listen(self, expired: list[MemberEvent], order: list[str]) -> Step:
        """A tick spent joining quietly: count it, keep saying HELLO, send no estimate (and report the
        neighbours that expired, as any tick does)."""
        self.ticks += 1
        self._calm = 0
        sends = self._hellos_due()
        if self.rules.listening_hellos:  # keep our neighbours from expiring us while we listen
            hello = self._hello(reply=False)
            sends.extend((endpoint, hello) for endpoint in order)
        return self._done(Step(sends=sends, events=expired))

    def link_lost(self, endpoint: str) -> Step:
        """Our connection to ``endpoint`` closed after it had been up: its process is gone (a kill -9
        closes its sockets, and TCP says so at once) or it closed the link. A neighbour is dropped
        now, as by a BYE, not after ``staleness_ticks`` of silence; were it alive, its next message
        would add it again. A host that dies or a cut link closes nothing: staleness finds those."""
        step = Step()
        neighbour = self.neighbours.pop(endpoint, None)
        if neighbour is not None:
            self._stirred = True
            self.duplicates.discard(endpoint)
            step.events.append(MemberEvent("neighbour-lost", {"endpoint": endpoint, "id": neighbour.id}))
        return self._done(step)

    def set_seeds(self, seeds: tuple[str, ...]) -> Step:
        """New seeds: HELLO now to those that are new and not yet neighbours (then every ``hello_every``
        ticks while they are not); seeds no longer listed get no more HELLOs, and a neighbour among them
        stays while it is heard."""
        new = tuple(dict.fromkeys(s for s in seeds if s != self.config.endpoint))
        added = [s for s in new if s not in self.seeds and s not in self.neighbours]
        self.seeds = new
        return self._done(Step(sends=[(seed, self._hello(reply=True)) for seed in added]))

    def set_id(self, new_id: int) -> Step:
        """Change M_i at run time; the estimate is clipped into the new [mu, M]."""
        config = replace(self.config, member_id=new_id)  # validates the new id
        old = self.member_id
        self._configure(config)
        self.member_id = new_id
        self.x = law.clip(self.x, config.mu, config.ceiling)
        self._history.clear()
        self._stirred = True
        step = Step(events=[MemberEvent("id-changed", {"old": old, "new": new_id})])
        step.events.extend(self._update_readout())
        step.events.extend(self._update_value())
        return self._done(step)

    def leave(self) -> Step:
        """Graceful leave: BYE to every neighbour. Rules 8: the caller has stopped our work; a claim we hold
        is released first, and said in one last ESTIMATE (a tick later than the last one), so that the
        next leader need not wait for it to age out."""
        bye = Bye(self.member_id, self.config.endpoint)
        order = sorted(self.neighbours)
        step = Step()
        if self.rules.fencing and self.holding and not self.listening:
            self._release(step.events)
            self.ticks += 1
            self._clock_before = self.ticks
            last = Estimate.of(self.member_id, self.config.endpoint, self.config.tick_epoch + self.ticks, self.x,
                               *self._news()).fenced(self.generation_seen, self._claims_to_relay())
            if self.config.relay:
                last = last.relayed()
            step.sends += [(endpoint, last) for endpoint in order]
        step.sends += [(endpoint, bye) for endpoint in order]
        return self._done(step)

    def resume(self, missed: int) -> Step:
        """Rules 8: the caller found that ``missed`` ticks passed without it running (a stall longer than the
        staleness: SIGSTOP, swapping, a suspended VM). What we believe may be that old: claim nothing and
        name no leader until the readout is confirmed again, from news heard after the stall (as after a
        join: ``_rounds_before_stable`` rounds). A claim of work outside the process stays held until
        ``work_stopped`` (its lease ran out meanwhile, or its supervisor is told to stop now)."""
        if isinstance(missed, bool) or not isinstance(missed, int) or missed < 1:
            raise ValueError(f"missed must be an integer >= 1, got {missed!r}")
        step = Step()
        if not self.rules.fencing:
            return self._done(step)
        self._history.clear()
        self._confirmations, self._last_confirmed = 0, None
        self._quorum_from = None
        step.events.append(MemberEvent("resumed", {"missed_ticks": missed, "tick": self.ticks}))
        step.events.extend(self._update_readout())
        return self._done(step)

    def quorum(self, members: int) -> Step:
        """``--expect``: our daemon now counts ``members`` members of our component (core/membership.py). Read
        at the next round: the readout names a leader only while they are more than half of ``expect`` and
        at most ``expect``, and a new claim waits ``quorum_wait_ticks`` of it."""
        if isinstance(members, bool) or not isinstance(members, int) or members < 0:
            raise ValueError(f"members must be an integer >= 0, got {members!r}")
        if self.config.expect is None:
            raise ValueError("a member without expect takes no quorum")
        before = self._quorum_reason
        self.members_counted = members
        self._quorum_reason = _reason_of(members, self.config.expect)
        step = Step()
        if self._quorum_reason != before:
            self._stirred = True
            step.events.append(MemberEvent("quorum", {"members": members, "expect": self.config.expect,
                                                      "reason": self.quorum_reason, "tick": self.ticks}))
        return self._done(step)

    @property
    def quorum_reason(self) -> str | None:
        """Why we name no leader under ``--expect`` (``_reason_of``), or None: we may. Read on every round: kept
        by ``quorum``, not made each time."""
        return self._quorum_reason

    def _quorum_waited(self) -> bool:
        """A stable leader with its gate open: has it counted a majority for ``quorum_wait_ticks``?"""
        if self.config.expect is None:
            return True
        if self._quorum_from is None:
            self._quorum_from = self.ticks
        if self.ticks - self._quorum_from < self.config.quorum_wait_ticks:
            return False
        self._quorum_from = None  # waited: the claim is taken now, and status shows no wait left
        return True

    def work_stopped(self) -> Step:
        """Rules 8: the caller's work outside the process (``run``'s command) is known to be gone: release
        our claim, unless we lead again (the caller starts the work again)."""
        step = Step()
        if self.holding and not self.readout.is_leader:
            self._release(step.events)
        return self._done(step)

    def _release(self, events: list[MemberEvent]) -> None:
        self.holding = False
        self._released_at = self.ticks
        self._stirred = True  # say it at the next round, not after a rest
        events.append(MemberEvent("claim-released", {"generation": self.generation, "tick": self.ticks}))

    def _done(self, step: Step) -> Step:
        step.readout = self.readout
        if step.events:  # a neighbour came or went, the readout or a claim changed: not mere moves (``following``)
            self._shaken_at = self.ticks
        return step

    # --- views ----------------------------------------------------------------

    def _hello(self, reply: bool) -> Hello:
        return Hello(self.member_id, self.config.endpoint, reply)

    def leader_view(self) -> dict[str, Any]:
        view = {"member": self.member_id, "leader": self.readout.leader, "state": self.readout.state,
                "estimate": self.x, "is_leader": self.readout.is_leader, "tick": self.ticks,
                "leader_value": self.leader_value(), "generation": self.leader_generation()}
        if self.config.expect is not None:
            view["quorum"] = {"members": self.members_counted, "expect": self.config.expect,
                              "reason": self.quorum_reason}
        return view

    def status_view(self) -> dict[str, Any]:
        """What ``status`` shows of the member besides the leader fields (changes nothing)."""
        return {"joining": self.listening, "neighbours": self.neighbour_view(),
                "duplicate_ids": sorted(self.duplicates), "k": self._last_k, "pace_ticks": self.pace,
                "awake_for": self.awake_for,
                "lost_messages_ticks_left": max(0, self._awake_until - self.ticks),
                "claim": {"holding": self.holding, "generation": self.generation,
                          "generation_seen": self.generation_seen, "waiting_for": list(self.waiting_for),
                          "hold_ticks": self.config.hold_ticks,
                          **({} if self.config.expect is None else {"quorum_wait_ticks": self._quorum_wait_left()})}}

    def _quorum_wait_left(self) -> int | None:
        """Ticks until a new claim may be taken (``_quorum_waited``), or None: not waiting."""
        if self._quorum_from is None:
            return None
        return max(0, self.config.quorum_wait_ticks - (self.ticks - self._quorum_from))

    def neighbour_view(self) -> list[dict[str, Any]]:
        return [{"endpoint": e, "id": n.id, "estimate": n.x, "age_ticks": self.ticks - n.last_heard}
                for e, n in sorted(self.neighbours.items())]
