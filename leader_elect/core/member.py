"""The member state machine: sans-I/O, deterministic, replayable.

One way in: ``step(input)``, an input value of core/inputs.py (``Start``, ``Tick``, ``Receive``,
``LinkLost``, ``SetId``, ``Leave``, ``Resume``, ``WorkStopped``), fed by the one ``Driver`` (core/driver.py),
returns one ``Step`` (its docstring is the output contract). Time is the
member's own tick count: the same inputs in the same order give the same Steps, bit for bit.
The rules, each written once below (why: docs/OPERATIONS.md, docs/PROTOCOL.md, docs/SAFETY.md):

0. Time is the member's tick count: ``tick(elapsed)`` advances it by ``elapsed`` (1, or more while
   the member rests, ``pace``); every timer below counts ticks.
1. Neighbours are keyed by endpoint: added by a HELLO or a first ESTIMATE, dropped by a BYE, a
   lost link or after ``staleness_ticks`` without a message. The last ESTIMATE to arrive is a
   neighbour's estimate, whatever its ``tick``.                   (``receive``, ``link_lost``)
2. Each tick runs the paper's law on the latest estimates, k = kappa / |N_i|, h from the
   excitation's ``h(t, x, previous)``.                                          (``tick``)
3. Quiet join: without an initial estimate, a member sends no ESTIMATE until it hears one
   (or ``listen_ticks`` pass), starts from the lowest heard clipped into [mu, M_i], and says
   HELLO to its neighbours meanwhile.                                (``_listen``, ``_start_from``)
4. Readout, from the news every ESTIMATE carries (a neighbour's own estimate is news about it,
   news is relayed the round after it arrived, and believed for a few of its own periods after it
   last advanced): ``stable`` on the lowest ID known to sit at its ID once no estimate known is at
   or below the ID under it; not before ``staleness_ticks`` rounds after the quiet join or an ID
   change; alone, only after ``isolation_ticks`` of silence unless it already led.
   (``_within_reach``, ``_belief``, ``_to_relay``, ``_confirmed``, ``_rounds_before_stable``, ``_compute_readout``)
   A ceiling is low news too (its member's x was its ID); and a ``low`` slot that would carry only
   what the message says anyway carries a rise: the later news of a member we told was low, now
   above the bar the readout sets.                                    (``_hear_news``, ``_low_slot``)
5. ``rules`` names the revision; recordings replay by theirs. Rules 1-2 (protocol v1): stable
   after a steady ``window``. Rules 3: on floor(x + 1e-9) (``defaults.candidate``) once it sat at
   its ID and no estimate known was below it; hearsay older than a neighbour's own estimate was
   taken, and the lowest of all news believed was relayed. Rules 4: news was believed for
   ``staleness_ticks`` after it last advanced, whatever its period. Rules 3-5: a member that joined or
   changed its ID waited a full ``window`` of rounds before it could say ``stable``, not
   ``staleness_ticks`` (``_rounds_before_stable``). Rules 3-6: a ceiling was not also low news, and
   the ``low`` slot carried only the lowest news that had arrived (or nothing).
6. Rules 8, fencing (docs/SAFETY.md, "Never two at once"): a member's claim to the leader's work is
   news too (``Claim``), relayed with every ESTIMATE and believed for its ``hold`` ticks after it last
   advanced. A member that becomes the stable leader claims (``is_leader``) only once no other claim
   is believed, under a generation one above the highest heard of (or kept: ``generation_floor``);
   a ``run`` member's claim lasts until its work has stopped (``work_stopped``), anyone else's
   until it stops leading. A holder that hears of a generation as high as its own from another member
   (a partition's other side) yields and claims again. ``resume(missed)``, a stall longer than the
   staleness: claim nothing until the readout is confirmed again from fresh news.
                                                                  (``_claim_gate``, ``_claims_to_relay``)
"""


from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from . import defaults, law
from .excitation import DEFAULT_MOMENTUM, Excitation, excitation_from_dict
from .inputs import Input, Leave, LinkLost, Receive, Resume, SetId, Start, Tick, WorkStopped
from .protocol import MAX_CLAIMS, MAX_HOLD_TICKS, Advert, Bye, Claim, Estimate, EstimateV1, Hello, Message, check_advert
from .protocol import MAX_ID as MAX_TICK

STABLE = "stable"
ELECTING = "electing"
#: Largest movement (in IDs) over the readout window that still counts as steady. An estimate
#: falling towards a lower leader moves more than this until it is close to its fixed point.
FALL_TOLERANCE = 0.01
#: An advertised value not refreshed for this many hello periods is forgotten.
ADVERT_TTL = 3
#: Behaviour revisions (module docstring). A recording names the revision it was made with, so
#: replay runs it by the same rules; recordings made before revisions were named are rules 1.
RULES = (1, 2, 3, 4, 5, 6, 7, 8)
CURRENT_RULES = 8
#: Rules 8: ticks added to a claim's hold beyond the holder's lease and rest: a supervisor woken late
#: and the kill of the command's group (docs/SAFETY.md, "Never two at once").
CLAIM_MARGIN_TICKS = 3
#: Rules 3: a confirmed readout must hold this many ticks in a row before it says ``stable``.
CONFIRM_TICKS = 3
#: Rules 3: news no longer believed is remembered this many ticks per hop it may travel, beyond
#: staleness (``_within_reach``): longer than old news can take to come back by any path, so that
#: none is ever taken again once forgotten.
NEWS_MEMORY_TICKS_PER_HOP = 2
#: Rules 5: news is believed for NEWS_BELIEF_PERIODS times the ticks between its last two advances
#: (the pace it arrives at: every round while it flows, every rest at rest), at least
#: NEWS_BELIEF_MIN_TICKS (a few messages lost in a row), at most ``staleness_ticks`` (``_belief``).
NEWS_BELIEF_PERIODS = 3
NEWS_BELIEF_MIN_TICKS = 10
#: Half the largest tick the protocol takes: room for 2**52 ticks after the latest epoch.
MAX_TICK_EPOCH = MAX_TICK // 2
NEWS_HOPS = defaults.NEWS_HOPS  # read on every piece of news: a module global, not an attribute
#: A news table's entry (``Member._lows``, ``Member._ceilings``): (value, its tick, hops, our tick when it
#: last advanced, our last tick that still believes it by its period, ``Member._belief``).
News = tuple[float, int, int, int, int]


def steady_candidate(window: Iterable[tuple[float, int, float]]) -> int | None:
    """The readout's steadiness rule over a full window of (x, candidate, h), oldest first: the
    candidate, if it did not change, is an ID (>= 1), and x moved by less than both half of what the
    excitation alone would have moved it and FALL_TOLERANCE; else None (electing)."""
    values, candidates, excitations = zip(*window, strict=True)  # one pass in C: on every tick
    candidate = candidates[-1]
    if candidate < 1 or candidates.count(candidate) != len(candidates):
        return None
    low = min(values)
    allowed = min(FALL_TOLERANCE, 0.5 * sum(excitations) * low)
    return None if max(values) - low > allowed else candidate


@dataclass(frozen=True)
class MemberConfig:
    """Everything that fixes a member's behaviour; recorded at start for replay."""

    member_id: int
    endpoint: str
    mu: float = defaults.MU
    kappa: float = defaults.KAPPA
    excitation: Excitation = DEFAULT_MOMENTUM
    staleness_ticks: int = defaults.STALENESS_TICKS
    window: int = defaults.WINDOW
    hello_every: int = defaults.HELLO_EVERY
    initial_estimate: float | None = None
    listen_ticks: int = defaults.LISTEN_TICKS
    isolation_ticks: int = defaults.ISOLATION_TICKS
    advertise: str | None = None  # what this member tells the others while it leads (an address)
    rules: int = CURRENT_RULES
    #: Ticks between rounds at rest (``Member.pace``); None: ``defaults.rest_ticks_for(staleness_ticks)``.
    rest_ticks: int | None = None
    #: Where the ticks it sends count from: its own ticks plus this. A process that starts later must
    #: send later ticks than any of its earlier processes did (the daemon: its start's wall-clock time
    #: in ticks), or news of it is taken for older than what its earlier process said and refused,
    #: beyond its neighbours, until that is forgotten (``_note``).
    tick_epoch: int = 0
    #: Rules 8: the lease (ticks) of work this member runs outside its own process while it leads (``run``:
    #: the supervisor kills the command unless renewed within it); None: no such work, the claim ends as
    #: the member stops leading.
    work_lease_ticks: int | None = None
    #: Rules 8: the highest generation this member had heard of before this process (the daemon keeps it on
    #: disk): a claim's generation is above it, so a restart of every member at once never issues a token
    #: lower than one a store has already accepted.
    generation_floor: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.member_id, bool) or not isinstance(self.member_id, int) or self.member_id < 1:
            raise ValueError(f"member id must be an integer >= 1, got {self.member_id!r}")
        law.check_value_bounds(str(self.member_id), self.member_id, self.mu)
        if not 0 < self.kappa <= 1:
            raise ValueError(f"kappa = {self.kappa!r} must be in (0, 1] so that k_i = kappa/|N_i| obeys eq. inq.ki_1")
        for name in ("staleness_ticks", "window", "hello_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if isinstance(self.listen_ticks, bool) or not isinstance(self.listen_ticks, int) or self.listen_ticks < 0:
            raise ValueError(f"listen_ticks must be an integer >= 0, got {self.listen_ticks!r}")
        if isinstance(self.isolation_ticks, bool) or not isinstance(self.isolation_ticks, int) or \
                self.isolation_ticks < self.staleness_ticks + self.window:
            raise ValueError(f"isolation_ticks must be an integer >= staleness_ticks + window "
                             f"({self.staleness_ticks + self.window}), got {self.isolation_ticks!r}")
        if self.advertise is not None:
            try:
                check_advert(self.advertise)
            except ValueError as error:
                raise ValueError(f"advertise: {error}") from None
        if self.rules not in RULES:
            raise ValueError(f"rules must be one of {RULES}, got {self.rules!r}")
        if self.initial_estimate is not None:
            law.check_estimate(str(self.member_id), self.initial_estimate)
        if isinstance(self.tick_epoch, bool) or not isinstance(self.tick_epoch, int) or \
                not 0 <= self.tick_epoch <= MAX_TICK_EPOCH:
            raise ValueError(f"tick_epoch must be an integer in [0, {MAX_TICK_EPOCH}], got {self.tick_epoch!r}")
        if self.work_lease_ticks is not None and (
                isinstance(self.work_lease_ticks, bool) or not isinstance(self.work_lease_ticks, int) or
                not 1 <= self.work_lease_ticks <= MAX_HOLD_TICKS - self.rest - CLAIM_MARGIN_TICKS):
            most = MAX_HOLD_TICKS - self.rest - CLAIM_MARGIN_TICKS
            raise ValueError(f"work_lease_ticks must be an integer in [1, {most}], got {self.work_lease_ticks!r}")
        if isinstance(self.generation_floor, bool) or not isinstance(self.generation_floor, int) or \
                not 0 <= self.generation_floor < MAX_TICK:
            raise ValueError(f"generation_floor must be an integer in [0, {MAX_TICK}), "
                             f"got {self.generation_floor!r}")
        if self.rest_ticks is not None:
            if isinstance(self.rest_ticks, bool) or not isinstance(self.rest_ticks, int) or self.rest_ticks < 1:
                raise ValueError(f"rest_ticks must be an integer >= 1, got {self.rest_ticks!r}")
            heard = defaults.REST_HEARD_PER_STALENESS
            if self.rest_ticks > 1 and self.rest_ticks * heard > self.staleness_ticks:
                raise ValueError(f"rest_ticks {self.rest_ticks} is too long for staleness_ticks "
                                 f"{self.staleness_ticks}: a resting neighbour must be heard {heard} times before "
                                 f"it would be dropped (at most {self.staleness_ticks // heard})")

    @property
    def rest(self) -> int:
        """Ticks between rounds at rest."""
        return defaults.rest_ticks_for(self.staleness_ticks) if self.rest_ticks is None else self.rest_ticks

    @property
    def hold_ticks(self) -> int:
        """Rules 8: for how many ticks after our news last advanced others believe our claim: our work's
        lease (it dies within it once we stop renewing), our rest (we renew at every round) and a margin."""
        return (self.work_lease_ticks or 0) + self.rest + CLAIM_MARGIN_TICKS

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MemberConfig:
        """Inverse of to_dict: how replay rebuilds a member from its recorded configuration."""
        # Recordings made before members listened on joining, or before rules were named, replay as
        # they ran: listen_ticks 0, rules 1.
        return cls(**{"listen_ticks": 0, "rules": 1, **data, "excitation": excitation_from_dict(data["excitation"])})

    def to_dict(self) -> dict[str, Any]:
        return {
            "member_id": self.member_id, "endpoint": self.endpoint, "mu": self.mu, "kappa": self.kappa,
            "excitation": self.excitation.to_dict(), "staleness_ticks": self.staleness_ticks,
            "window": self.window, "hello_every": self.hello_every, "initial_estimate": self.initial_estimate,
            "listen_ticks": self.listen_ticks, "isolation_ticks": self.isolation_ticks, "advertise": self.advertise,
            "rules": self.rules, "rest_ticks": self.rest_ticks, "tick_epoch": self.tick_epoch,
            **({} if self.work_lease_ticks is None else {"work_lease_ticks": self.work_lease_ticks}),
            **({"generation_floor": self.generation_floor} if self.generation_floor else {}),
        }


@dataclass
class Neighbour:
    id: int
    x: float | None
    last_heard: int
    since: int
    tick: int = 0  # its tick as of its last ESTIMATE


@dataclass(frozen=True)
class Readout:
    leader: int | None
    state: str
    is_leader: bool


#: The readout of a member that names no leader (immutable, so one object serves every such Step).
NO_LEADER = Readout(None, ELECTING, False)


@dataclass(frozen=True)
class MemberEvent:
    """Something that happened: ``kind`` is one of the names below, ``data`` its fields."""

    kind: str  # neighbour-joined | neighbour-left | neighbour-expired | leader-changed | leader-value | id-changed
    #            | duplicate-id
    data: dict[str, Any]


class TickRecord(NamedTuple):
    """The inputs and result of one tick: what replay recomputes and compares. A named tuple, not a
    dataclass: one is made every round, and a frozen dataclass cost a tenth of the round's law."""

    tick: int
    x_before: float
    x_after: float
    M: float
    mu: float
    k: float
    h: float
    neighbours: tuple[tuple[str, float], ...]


@dataclass
class Step:
    """Everything a caller acts on after one input, and the only thing it needs to read.

    Every input (``start``, ``tick``, ``receive``, ``set_id``, ``leave``) returns one:

    - ``sends``: the messages to send, (endpoint, message), in order;
    - ``events``: what happened, in order (``MemberEvent.kind`` lists the kinds);
    - ``tick``: the law's inputs and result when the input was a tick that ran the law, None
      otherwise (a message, an ID change, a tick spent joining quietly);
    - ``readout``: the readout after the input (leader, state, is_leader).

    The same inputs in the same order give the same Steps, bit for bit: that is what the
    recording keeps and what replay compares. For what a control client is shown, ask
    ``leader_view()`` and ``status_view()``, which change nothing.
    """

    sends: list[tuple[str, Message]] = field(default_factory=list)
    events: list[MemberEvent] = field(default_factory=list)
    tick: TickRecord | None = None
    readout: Readout = NO_LEADER


def woken_elapsed(pace: int, scheduled: int) -> int:
    """The ``elapsed`` of the next tick once an input has come in: ``scheduled``, unless that input ended
    a rest (``pace`` fell below it); then 1, the next round one tick after the last, and the caller
    runs the ticks already due at once, as after any lateness. So the ticks a neighbour hears still
    step by 1 or the rest, which a lost message would not (``receive``). The daemon wakes so for a
    lost link; the virtual network for the same and, if asked, for any input."""
    return scheduled if pace >= scheduled else 1


def tick_fields(record: TickRecord) -> dict[str, Any]:
    """A TickRecord as JSON-ready fields (floats round-trip exactly through JSON)."""
    return {"tick": record.tick, "x_before": record.x_before, "x_after": record.x_after, "M": record.M,
            "mu": record.mu, "k": record.k, "h": record.h, "neighbours": [list(n) for n in record.neighbours]}


class Member:
    def __init__(self, config: MemberConfig, seeds: tuple[str, ...] = ()) -> None:
        self.config = config
        self.member_id = config.member_id
        self.seeds = tuple(s for s in seeds if s != config.endpoint)
        self.x = float(config.member_id if config.initial_estimate is None else config.initial_estimate)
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
        self._lows: dict[int, News] = {}  # origin -> (value, tick, hops, heard at, believed until)
        self._ceilings: dict[int, News] = {}  # the value: 1.0 at its ID, else 0.0
        #: At most the oldest "heard at" in the news tables: noting news only ever sets it to now, so the
        #: tables need a pass to forget old news only once the forgetting horizon passes this.
        self._news_noted_since = 0
        #: Rules 3: what we know (``_within_reach``), sent with every ESTIMATE.
        self._known: tuple[float | None, int, int, int, int, int, int] = (None, 0, 0, 0, 0, 0, 0)
        self._confirmations = 0  # consecutive ticks that confirmed _last_confirmed
        self._last_confirmed: int | None = None
        self._calm = 0  # consecutive calm rounds (``pace``)
        self._stirred = False  # something arrived since the last tick that ends a rest
        self._awake_until = 0  # no rest before this tick: messages were lost lately (``pace``)
        #: Rules 7: the news we last put in our ``low`` slot, by the member it is about: (value, our tick).
        self._told: dict[int, tuple[float, int]] = {}
        self._clock_before = 0  # our tick count before the current tick advanced it (``_due``)
        #: Rules 8: claims by the member they are about: (tick, hops, our tick when it last advanced,
        #: generation, hold); the highest generation heard of; our own claim.
        self._claims: dict[int, tuple[int, int, int, int, int]] = {}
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
        self._configure(config)

    def _configure(self, config: MemberConfig) -> None:
        """Take ``config`` (at the start, and again after an ID change) and what the rules derive from it,
        once: the hot paths read these on every message and round."""
        self.config = config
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
        if known is None:
            known = self.neighbours[endpoint] = Neighbour(message.id, None, self.ticks, self.ticks)  # type: ignore[attr-defined]
            self._stirred = True
            step.events.append(MemberEvent("neighbour-joined", {"endpoint": endpoint, "id": message.id}))  # type: ignore[attr-defined]
            if isinstance(message, Hello) and message.reply:
                step.sends.append((endpoint, self._hello(reply=False)))
        known.last_heard = self.ticks
        known.id = message.id  # type: ignore[attr-defined]
        if known.id == self.member_id or self.duplicates:
            step.events.extend(self._check_duplicate(endpoint, known.id))
        kind = type(message)  # message classes are final: one lookup instead of an isinstance per branch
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
            rules = self.config.rules
            if rules >= 4:
                self._hear_directly(message)
            if rules >= 3:
                self._hear_news(message)
            if rules >= 8 and (message.claims or message.generation > self.generation_seen):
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
        M = float(self.member_id)
        self.x = x = law.excited_update(before, [x for _, x in heard], M, config.mu, k, h)
        step.tick = TickRecord(self.ticks, before, x, M, config.mu, k, h, heard)
        self._last_k = k
        self._history.append((x, defaults.candidate(x), h))
        self.ticks += 1
        if config.rules >= 3:
            self._known = self._within_reach()
        step.events.extend(self._update_readout())
        if config.rules >= 8:
            self._handing_over = self._handover_under_way()
        calm = not expired and not self._stirred and abs(x - before) <= defaults.REST_MOVE and \
            self.readout.state == STABLE
        self._calm = self._calm + 1 if calm else 0
        self._stirred = False
        if config.rules >= 3:
            estimate: Message = Estimate.of(self.member_id, config.endpoint, config.tick_epoch + self.ticks, x,
                                            *self._news())
            if config.rules >= 8:
                estimate = estimate.fenced(self.generation_seen, self._claims_to_relay())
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
        if self._calm < defaults.REST_CALM_ROUNDS or self._stirred or self.listening or \
                self.ticks < self._awake_until or self._handing_over:
            return 1
        return self.config.rest

    def _start_from(self, lowest_heard: float) -> None:
        """End the quiet join: the initial state is the lowest estimate heard, within [mu, M_i]."""
        self.listening = False
        self.x = self._previous_x = law.clip(lowest_heard, self.config.mu, float(self.member_id))
        self._history.clear()

    def _listen(self, expired: list[MemberEvent], order: list[str]) -> Step:
        """A tick spent joining quietly: count it, keep saying HELLO, send no estimate (and report the
        neighbours that expired, as any tick does)."""
        self.ticks += 1
        self._calm = 0
        sends = self._hellos_due()
        if self.config.rules >= 2:  # keep our neighbours from expiring us while we listen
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

    def set_id(self, new_id: int) -> Step:
        """Change M_i at run time; the estimate is clipped into the new [mu, M]."""
        config = replace(self.config, member_id=new_id)  # validates the new id
        old = self.member_id
        self._configure(config)
        self.member_id = new_id
        self.x = law.clip(self.x, config.mu, float(new_id))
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
        if self.config.rules >= 8 and self.holding and not self.listening:
            self._release(step.events)
            self.ticks += 1
            self._clock_before = self.ticks
            last = Estimate.of(self.member_id, self.config.endpoint, self.config.tick_epoch + self.ticks, self.x,
                               *self._news()).fenced(self.generation_seen, self._claims_to_relay())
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
        if self.config.rules < 8:
            return self._done(step)
        self._history.clear()
        self._confirmations, self._last_confirmed = 0, None
        step.events.append(MemberEvent("resumed", {"missed_ticks": missed, "tick": self.ticks}))
        step.events.extend(self._update_readout())
        return self._done(step)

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
        return step

    # --- readout --------------------------------------------------------------

    @staticmethod
    def _candidate(x: float) -> int:
        return defaults.candidate(x)

    def _hear_news(self, message: Estimate) -> None:
        """Rules 3: note the news the sender relays, keyed by the member it is about; only a later tick
        of that member replaces what we have (a slower path brings older news), and news that has
        come NEWS_HOPS hops is not taken. What the sender says of itself is its estimate, which the
        neighbour table holds."""
        if message.low is not None and message.low_from not in (0, message.id):
            self._note(self._lows, message.low_from, message.low_tick, message.low_hops + 1, message.low)
        if message.ceiling and message.ceiling != message.id:
            self._note(self._ceilings, message.ceiling, message.ceiling_tick, message.ceiling_hops + 1, 1.0)
            if self.config.rules >= 7:  # its member's x was its ID at that tick: low news as well
                self._note(self._lows, message.ceiling, message.ceiling_tick, message.ceiling_hops + 1,
                           float(message.ceiling))

    def _hear_directly(self, message: Estimate) -> None:
        """Rules 4: a neighbour's own estimate is the latest news about it, so it goes into the news
        tables too: relayed news about it from an earlier tick of its own is then refused by ``_note``
        (a slower path brings older news), whoever relays it, also after the neighbour is gone.
        Without this, a neighbour that has risen stayed low, as hearsay, for staleness ticks."""
        self._note(self._lows, message.id, message.tick, 1, message.x)
        self._note(self._ceilings, message.id, message.tick, 1, 1.0 if message.x == message.id else 0.0)

    def _note(self, table: dict[int, News], origin: int, tick: int, hops: int, value: float) -> None:
        if origin == self.member_id or hops > NEWS_HOPS:
            return  # our own news is our own state, never hearsay; news from too far is not taken
        held = table.get(origin)
        if held is None or tick > held[1]:
            period = self._rest if held is None else self.ticks - held[3]
            beliefs = self._beliefs
            belief = beliefs[period] if period < len(beliefs) else self.config.staleness_ticks
            table[origin] = (value, tick, hops, self.ticks, self.ticks + belief)

    def _belief(self, period: int) -> int:
        """Rules 5: for how many ticks after it last advanced news is believed, given the ticks between
        its last two advances. A live member's news advances at every hop each round it runs (it is
        relayed the round after it arrived), so news that stopped for a few of its own periods has
        stopped: its member left, or rose above lower news that now goes in its place. Believed for
        staleness, a climbing member's estimate held the readout back for a whole staleness after it
        had passed the ID that mattered. Never less than NEWS_BELIEF_MIN_TICKS: news lost for a few
        rounds is still believed. (While our links lose messages, ``_within_reach`` believes all news
        for staleness instead.)"""
        return min(self.config.staleness_ticks, max(NEWS_BELIEF_MIN_TICKS, NEWS_BELIEF_PERIODS * period))

    def _within_reach(self) -> tuple[float | None, int, int, int, int, int, int]:
        """Rules 3: (low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops): the lowest
        estimate we know of and the lowest ID we know of sitting at its own ID, from us, our neighbours
        and the news they relay. News of a member whose tick has not advanced for ``staleness_ticks``
        (it left, crashed, is cut off, or its estimate left its ID) is no longer believed, as a silent
        neighbour is dropped. It is remembered for longer than it can take to come back (NEWS_HOPS hops
        at NEWS_MEMORY_TICKS_PER_HOP ticks each), so that the same old news relayed again round a cycle
        is not taken again; without this, forgotten news taken again kept a grid electing for seconds.
        This makes a departed leader's news die out on any topology."""
        forgotten = self.ticks - self.config.staleness_ticks - NEWS_MEMORY_TICKS_PER_HOP * NEWS_HOPS
        if forgotten > self._news_noted_since:  # else nothing noted is old enough to forget: no pass over it
            for table in (self._lows, self._ceilings):
                for origin in [o for o, entry in table.items() if entry[3] < forgotten]:
                    del table[origin]
            self._news_noted_since = min([entry[3] for table in (self._lows, self._ceilings)
                                          for entry in table.values()], default=self.ticks)
        oldest_told = self.ticks - self.config.staleness_ticks  # nobody believes it any longer
        if self._told:
            for origin in [o for o, (_, at) in self._told.items() if at < oldest_told]:
                del self._told[origin]
        lows, ceilings = self._candidates(self._believed_since())
        heard = [n for n in self.neighbours.values() if n.x is not None]
        lows += [(n.x, n.id, -n.tick, 1) for n in heard]
        ceilings += [(n.id, -n.tick, 1) for n in heard if n.x == n.id]
        return self._lowest(lows, ceilings)

    def _believed_since(self) -> int | None:
        """What is believed, as ``_counts`` takes it. Rules 5: news by its period (``_belief``, None here),
        but news noted within staleness, as before, while our links lose messages (``_awake_until``, the
        sign that keeps us from resting): relayed news misses rounds at every lossy hop, and on links
        losing 20% news believed for 10 ticks ran out now and then and the readout flickered
        (docs/SAFETY.md)."""
        by_period = self.config.rules >= 5 and self.ticks >= self._awake_until
        return None if by_period else self.ticks - self.config.staleness_ticks

    def _counts(self, news: News, since: int | None) -> bool:
        """News noted (advanced) at our tick ``since`` or later; for ``since`` None, news still believed by
        ``_belief``."""
        return news[3] >= since if since is not None else self.ticks <= news[4]

    def _to_relay(self) -> tuple[float | None, int, int, int, int, int, int]:
        """Rules 4: what we relay is the lowest of the news that advanced since our last round (and our
        own state), not of all we believe: news is relayed once per hop, the round after it arrived.
        News we held without relaying (something lower hid it) and relayed when that died passed for
        fresh at every hop after, and lived staleness ticks more at each: on a grid, news of a member
        that had long risen kept readouts electing for a hundred rounds. A live member's news advances
        every round it runs, so it still flows; and a member's readout still reads all it believes."""
        lows, ceilings = self._candidates(self._clock_before)
        return self._lowest(lows, ceilings)

    def _candidates(self, since: int | None) -> tuple[list[tuple[float, int, int, int]], list[tuple[int, int, int]]]:
        """Our own state and the news noted (advanced) at our tick ``since`` or later (None: the news still
        believed by ``_belief``), as candidates (value, origin, -tick, hops) and (ID, -tick, hops): the
        lowest wins, and of the same news the latest."""
        lows = [(self.x, self.member_id, -self.ticks, 0)]
        ceilings = [(self.member_id, -self.ticks, 0)] if self.x == self.member_id else []
        # ``_counts`` written out twice, once for each kind of ``since``: this runs twice a round over every
        # member we hear of, and the call per entry was most of a round's cost.
        if since is None:
            ticks = self.ticks
            lows += [(news[0], origin, -news[1], news[2]) for origin, news in self._lows.items() if ticks <= news[4]]
            ceilings += [(origin, -news[1], news[2]) for origin, news in self._ceilings.items()
                         if news[0] and ticks <= news[4]]
        else:
            lows += [(news[0], origin, -news[1], news[2]) for origin, news in self._lows.items() if news[3] >= since]
            ceilings += [(origin, -news[1], news[2]) for origin, news in self._ceilings.items()
                         if news[0] and news[3] >= since]
        return lows, ceilings

    @staticmethod
    def _lowest(lows: list[tuple[float, int, int, int]], ceilings: list[tuple[int, int, int]]) \
            -> tuple[float | None, int, int, int, int, int, int]:
        low, low_from, low_tick, low_hops = min(lows)
        ceiling, ceiling_tick, ceiling_hops = min(ceilings) if ceilings else (0, 0, 0)
        return low, low_from, -low_tick, low_hops, ceiling, -ceiling_tick, ceiling_hops

    def _news(self) -> tuple[float | None, int, int, int, int, int, int]:
        """What we relay: our ``_known`` (rules 4: ``_to_relay``), except what our own fields already say
        (news about us is our x, our ID and our tick), which is left out (None / 0) so it costs nothing
        on the wire or on disk."""
        relayed = self._to_relay() if self.config.rules >= 4 else self._known
        low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops = relayed
        if low_from == self.member_id:
            low, low_from, low_tick, low_hops = None, 0, 0, 0
        if ceiling == self.member_id:
            ceiling, ceiling_tick, ceiling_hops = 0, 0, 0
        if self.config.rules >= 7:
            low, low_from, low_tick, low_hops = self._low_slot(low, low_from, low_tick, low_hops, ceiling, ceiling_tick)
        return low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops

    def _low_slot(self, low: float | None, low_from: int, low_tick: int, low_hops: int, ceiling: int,
                  ceiling_tick: int) -> tuple[float | None, int, int, int]:
        """Rules 7: what the ``low`` slot carries. When it would say only what the message says anyway (our
        own estimate, or the ceiling's news, which a receiver of rules 7 takes as low news too), it
        carries a rise (``_rise``). Whatever it carries is remembered as told."""
        if low is None or (low_from == ceiling and low == ceiling and low_tick == ceiling_tick):
            if ceiling:
                self._told[ceiling] = (float(ceiling), self.ticks)
            rise = self._rise()
            if rise is not None:
                low, low_from, low_tick, low_hops = rise
        if low is not None:
            self._told[low_from] = (low, self.ticks)
        return low, low_from, low_tick, low_hops

    def _rise(self) -> tuple[float, int, int, int] | None:
        """Rules 7: the later news of a member whose news we told at or below the bar (the lowest ID we know
        at its ID, less 1), which we now believe above it; the most lately told first. Relays forward
        only the lowest news that arrived, so when a climbing member rose past the bar, the members we
        had told its lower news kept it, believed for a few periods, and it held their readouts back
        after the climb was done (docs/SAFETY.md, "A rise follows the low it replaced"). None if there
        is nothing to correct."""
        bar = self._known[4] - 1
        since, best = self._believed_since(), None
        for origin, (told, at) in self._told.items():
            news = self._lows.get(origin)
            if told > bar or news is None or news[0] <= bar or (best is not None and (at, -origin) <= best[0]):
                continue
            if self._counts(news, since):
                best = ((at, -origin), (news[0], origin, news[1], news[2]))
        return None if best is None else best[1]

    def _confirmed(self) -> int | None:
        """Rules 3: the candidate, if every estimate within reach is at least it and a member with it as
        its ID sits at its ID within reach (docs/SAFETY.md); else None. Rules 4: the lowest ID within
        reach sitting at its ID, if no estimate within reach is at or below the ID under it: a member
        with a lower ID d holds x <= d, so that is enough, whatever our own estimate or the others'
        still climbing (after a leader left) or falling (towards a lower joiner) on their way."""
        low, ceiling = self._known[0], self._known[4]
        if self.config.rules >= 4:
            return ceiling if ceiling >= 1 and low is not None and low > ceiling - 1 else None
        candidate = self._candidate(self.x)
        if candidate < 1 or ceiling != candidate or low is None:
            return None
        return candidate if low >= candidate - defaults.READOUT_TOLERANCE else None

    def _compute_readout(self) -> Readout:
        window = self._history
        if len(window) < self._stable_after or (self.config.rules < 2 and self.seeds and not self.neighbours):
            return NO_LEADER
        if self.config.rules >= 2 and not self.neighbours and not self.readout.is_leader and \
                self.ticks - self._last_heard_anyone < self.config.isolation_ticks:
            return NO_LEADER  # alone, but maybe only for a moment
        if self.config.rules >= 3:
            confirmed = self._confirmed()
            self._confirmations = self._confirmations + 1 if confirmed is not None and \
                confirmed == self._last_confirmed else (1 if confirmed is not None else 0)
            self._last_confirmed = confirmed
            candidate = confirmed if self._confirmations >= CONFIRM_TICKS else None
        else:
            candidate = steady_candidate(window)
        if candidate is None:
            return NO_LEADER
        is_leader = self.x == self.member_id == candidate
        if is_leader and self.config.rules >= 8:
            # A rivalled holder yields, to claim again through the gate; a new claim waits at the gate.
            is_leader = not self._rivalled if self.holding else self._claim_gate()
        held = self.readout
        if held.leader == candidate and held.is_leader == is_leader and held.state == STABLE:
            return held  # the same readout: no new object each round
        return Readout(candidate, STABLE, is_leader)

    def _rounds_before_stable(self) -> int:
        """Rounds a member runs (after its quiet join, or after its ID changed) before its readout may say
        ``stable``. Rules 1-2 read steadiness off a full ``window``. From rules 6 the news is what is read,
        and no news is believed for longer than ``staleness_ticks`` (``_belief``): a member that has
        listened that long has heard what its neighbours relay of everything still believed, as any
        member has; waiting the rest of the window only kept a restarted member `electing` (rules 3-5:
        the window, 40 rounds against 25)."""
        if self.config.rules < 6:
            return self.config.window
        return min(self.config.window, self.config.staleness_ticks)

    def _update_readout(self) -> list[MemberEvent]:
        waiting = self.waiting_for
        new = self._compute_readout()
        events = []
        if self.waiting_for != waiting and self.waiting_for:
            events.append(MemberEvent("claim-waiting", {"holders": list(self.waiting_for), "tick": self.ticks}))
        if new is self.readout or new == self.readout:
            return events
        old, self.readout = self.readout, new
        if self.config.rules >= 8:
            if new.is_leader and not self.holding:
                self._claim(events)
            elif not new.is_leader and self.holding and self.config.work_lease_ticks is None:
                self._release(events)
        if not new.is_leader:
            self.waiting_for = self.waiting_for if new.leader == self.member_id else ()
        events.append(MemberEvent("leader-changed", {
            "old_leader": old.leader, "leader": new.leader, "state": new.state, "is_leader": new.is_leader,
            "tick": self.ticks, **({"generation": self.generation} if new.is_leader and self.config.rules >= 8 else {}),
        }))
        return events

    # --- fencing (rules 8) ------------------------------------------------------

    def _claim_gate(self) -> bool:
        """Rules 8: may the stable leader that we are claim now? Only while no other member's claim is
        believed (its holder may still run the work: it has not said it released, and its news has not
        been silent for its hold). Sets ``waiting_for``."""
        ticks = self.ticks
        self.waiting_for = tuple(sorted(origin for origin, (_, _, heard_at, _, hold) in self._claims.items()
                                        if hold and ticks - heard_at <= hold))
        return not self.waiting_for

    def _claim(self, events: list[MemberEvent]) -> None:
        """Take the claim: a generation above every one heard of (and kept from before: ``generation_floor``),
        so that a later leader's token is greater than every earlier one it could have heard of."""
        self.generation = self.generation_seen + 1
        self.generation_seen = self.generation
        self.holding = True
        self._rivalled = False
        self._released_at = None
        self.waiting_for = ()
        events.append(MemberEvent("claim-taken", {"generation": self.generation, "tick": self.ticks}))

    def _hear_claims(self, message: Estimate) -> None:
        """Rules 8: note the claims the sender relays (its own among them), as ``_note`` notes news: only a
        later tick of the claim's member replaces what we have; and the highest generation heard of."""
        if message.generation > self.generation_seen:
            self.generation_seen = message.generation
        if self.holding and message.generation > self.generation:
            self._rivalled = True
        ticks, own = self.ticks, self.member_id
        for origin, tick, hops, generation, hold in message.claims:
            if generation > self.generation_seen:
                self.generation_seen = generation
            if origin == own or hops >= NEWS_HOPS:
                continue
            if self.holding and generation >= self.generation:
                self._rivalled = True
            held = self._claims.get(origin)
            if held is None or tick > held[0]:
                self._claims[origin] = (tick, hops + 1, ticks, generation, hold)
                if held is None or bool(held[4]) != bool(hold):  # a claim taken or released: pass it on now
                    self._stirred = self.claims_moved = True

    def _claims_to_relay(self) -> tuple[Claim, ...]:
        """Rules 8: our own claim (held, or released lately: said for a staleness so that whoever believes
        it hears it end) and the claims that advanced since our last round (relayed once per hop, as news
        is), holding ones first, at most MAX_CLAIMS. Claims long silent are forgotten here."""
        config, ticks = self.config, self.ticks
        claims = []
        if self.holding or (self._released_at is not None and ticks - self._released_at <= config.staleness_ticks):
            claims.append(Claim(self.member_id, config.tick_epoch + ticks, 0, self.generation,
                                config.hold_ticks if self.holding else 0))
        if self._claims:
            since = self._clock_before
            horizon = ticks - config.staleness_ticks - NEWS_MEMORY_TICKS_PER_HOP * NEWS_HOPS
            for origin in [o for o, entry in self._claims.items() if entry[2] + entry[4] < horizon]:
                del self._claims[origin]
            fresh = sorted(((not entry[4], origin), Claim(origin, entry[0], entry[1], entry[3], entry[4]))
                           for origin, entry in self._claims.items() if entry[2] >= since)
            claims += [claim for _, claim in fresh[:MAX_CLAIMS - len(claims)]]
        return tuple(claims)

    def _handover_under_way(self) -> bool:
        if self.waiting_for or (self.holding and not self.readout.is_leader):
            return True
        leader, ticks = self.readout.leader, self.ticks
        return any(hold and origin != leader and ticks - heard_at <= hold
                   for origin, (_, _, heard_at, _, hold) in self._claims.items())

    def leader_generation(self) -> int | None:
        """The generation of the stable leader's claim as we know it: ours while we lead, else the latest
        claim heard from our readout's leader (None: none heard, or no stable leader)."""
        if self.readout.is_leader:
            return self.generation
        leader = self.readout.leader
        if leader is None or self.readout.state != STABLE:
            return None
        entry = self._claims.get(leader)
        return None if entry is None or not entry[4] else entry[3]

    # --- views ----------------------------------------------------------------

    def _hello(self, reply: bool) -> Hello:
        return Hello(self.member_id, self.config.endpoint, reply)

    def leader_view(self) -> dict[str, Any]:
        return {"member": self.member_id, "leader": self.readout.leader, "state": self.readout.state,
                "estimate": self.x, "is_leader": self.readout.is_leader, "tick": self.ticks,
                "leader_value": self.leader_value(), "generation": self.leader_generation()}

    def status_view(self) -> dict[str, Any]:
        """What ``status`` shows of the member besides the leader fields (changes nothing)."""
        return {"joining": self.listening, "neighbours": self.neighbour_view(),
                "duplicate_ids": sorted(self.duplicates), "k": self._last_k, "pace_ticks": self.pace,
                "claim": {"holding": self.holding, "generation": self.generation,
                          "generation_seen": self.generation_seen, "waiting_for": list(self.waiting_for),
                          "hold_ticks": self.config.hold_ticks}}

    def neighbour_view(self) -> list[dict[str, Any]]:
        return [{"endpoint": e, "id": n.id, "estimate": n.x, "age_ticks": self.ticks - n.last_heard}
                for e, n in sorted(self.neighbours.items())]
