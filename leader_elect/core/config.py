"""A member's configuration: everything that fixes its behaviour, checked once, recorded at start for replay."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from . import defaults, law
from .excitation import DEFAULT_MOMENTUM, Excitation, excitation_from_dict
from .protocol import MAX_EXPECT, MAX_HOLD_TICKS
from .rules import CURRENT_RULES, rules_of
from .wire import MAX_ID as MAX_TICK
from .wire import check_advert

#: A relay's M_i (``MemberConfig.relay``): above every ID, so its estimate never bounds the election's.
RELAY_CEILING = float(MAX_TICK)

#: Rules 8: ticks added to a claim's hold beyond the holder's lease and rest: a supervisor woken late
#: and the kill of the command's group (docs/SAFETY.md, "Never two at once").
CLAIM_MARGIN_TICKS = 3
#: Half the largest tick the protocol takes: room for 2**52 ticks after the latest epoch.
MAX_TICK_EPOCH = MAX_TICK // 2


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
    #: The member only relays this election (docs/ALGORITHM.md, "Relays"): it runs the law with M_i =
    #: RELAY_CEILING, so the news crosses it, never sits at its ID, and so never leads; ``member_id`` only
    #: names it among the election's members.
    relay: bool = False
    #: ``--expect`` (docs/SAFETY.md, "Partition-safe when asked"): the members the cluster is meant to have;
    #: the member names a leader and claims only while its daemon counts more than half of them from fresh
    #: news (``Member.quorum``, core/membership.py). None: every component elects its own leader.
    expect: int | None = None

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
        rules_of(self.rules)  # ValueError for a revision that does not exist
        if not isinstance(self.relay, bool):
            raise ValueError(f"relay must be true or false, got {self.relay!r}")
        if self.expect is not None and (isinstance(self.expect, bool) or not isinstance(self.expect, int) or
                                        not 1 <= self.expect <= MAX_EXPECT):
            raise ValueError(f"expect must be an integer in [1, {MAX_EXPECT}], got {self.expect!r}")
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
    def ceiling(self) -> float:
        """M_i of the law: the ID, or a relay's RELAY_CEILING."""
        return RELAY_CEILING if self.relay else float(self.member_id)

    @property
    def rest(self) -> int:
        """Ticks between rounds at rest."""
        return defaults.rest_ticks_for(self.staleness_ticks) if self.rest_ticks is None else self.rest_ticks

    @property
    def hold_ticks(self) -> int:
        """Rules 8: for how many ticks after our news last advanced others believe our claim: our work's
        lease (it dies within it once we stop renewing), our rest (we renew at every round) and a margin."""
        return (self.work_lease_ticks or 0) + self.rest + CLAIM_MARGIN_TICKS

    @property
    def membership_hop_ticks(self) -> int:
        """``--expect``: the most ticks one hop adds to the news of a member: a rest until the receiver's next
        round, and two ticks for the message in flight."""
        return self.rest + 2

    @property
    def announce_after_ticks(self) -> int:
        """``--expect``: a daemon counts itself, and says so, only after running this long: an earlier process
        of it (under another endpoint, another key) is then no longer counted anywhere: its last entry is
        fresh for ``staleness_ticks`` after it crossed the whole cluster (docs/SAFETY.md)."""
        return self.staleness_ticks + (self.expect or 1) * self.membership_hop_ticks

    @property
    def quorum_wait_ticks(self) -> int:
        """``--expect``: ticks a stable leader must have counted a majority (its gate open) before it claims:
        longer than a count left over from before a partition can last on the minority side (its news fresh
        for ``staleness_ticks`` after crossing at most expect // 2 + 1 hops there, on a clock up to
        MAX_LAG_TICKS behind), and then the minority holder's lease and the supervisor's margin: by then it
        has stopped claiming and its work is gone."""
        hops = (self.expect or 1) // 2 + 1
        return self.staleness_ticks + hops * self.membership_hop_ticks + defaults.MAX_LAG_TICKS + \
            (self.work_lease_ticks or 0) + CLAIM_MARGIN_TICKS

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
            **({"relay": True} if self.relay else {}),
            **({} if self.expect is None else {"expect": self.expect}),
        }
