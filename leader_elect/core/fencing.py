"""Fencing (rules 8; docs/SAFETY.md, "Never two at once"): claims to the leader's work, relayed as news.

A member that becomes the stable leader claims only once no other claim is believed (the claim gate),
under a generation above every one heard of; claims travel with every ESTIMATE and are believed for
their ``hold`` after they last advanced. ``Fencing`` is that part of ``Member`` (core/member.py).
"""

from __future__ import annotations

from typing import NamedTuple

from .news import NEWS_HOPS, NEWS_MEMORY_TICKS_PER_HOP
from .outputs import STABLE, MemberEvent
from .protocol import MAX_CLAIMS, Claim, Estimate


class HeldClaim(NamedTuple):
    """A claim as we believe it (``_claims``, by the member it is about)."""

    tick: int  # its member's tick (on the wire)
    hops: int  # from us
    heard_at: int  # our tick when it last advanced
    generation: int
    hold: int  # ticks it is believed after it last advanced; 0: released


class Fencing:
    """The claims of ``Member`` (which holds the state they read)."""

    def _claim_gate(self) -> bool:
        """Rules 8: may the stable leader that we are claim now? Only while no other member's claim is
        believed (its holder may still run the work: it has not said it released, and its news has not
        been silent for its hold). Sets ``waiting_for``."""
        ticks = self.ticks
        self.waiting_for = tuple(sorted(origin for origin, held in self._claims.items()
                                        if held.hold and ticks - held.heard_at <= held.hold))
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
            if held is None or tick > held.tick:
                self._claims[origin] = tuple.__new__(HeldClaim, (tick, hops + 1, ticks, generation, hold))
                if held is None or bool(held.hold) != bool(hold):  # a claim taken or released: pass it on now
                    self._stirred = self.claims_moved = True
                    self._shaken_at = ticks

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
            for origin in [o for o, held in self._claims.items() if held.heard_at + held.hold < horizon]:
                del self._claims[origin]
            fresh = sorted(((not held.hold, origin), Claim(origin, held.tick, held.hops, held.generation, held.hold))
                           for origin, held in self._claims.items() if held.heard_at >= since)
            claims += [claim for _, claim in fresh[:MAX_CLAIMS - len(claims)]]
        return tuple(claims)

    def _handover_under_way(self) -> bool:
        """A claim is believed whose member is not the leader we read, or we wait for one, or we still hold
        while we do not lead: no rest meanwhile (``Member.pace``)."""
        if self.waiting_for or (self.holding and not self.readout.is_leader):
            return True
        leader, ticks = self.readout.leader, self.ticks
        return any(held.hold and origin != leader and ticks - held.heard_at <= held.hold
                   for origin, held in self._claims.items())

    def leader_generation(self) -> int | None:
        """The generation of the stable leader's claim as we know it: ours while we lead, else the latest
        claim heard from our readout's leader (None: none heard, or no stable leader)."""
        if self.readout.is_leader:
            return self.generation
        leader = self.readout.leader
        if leader is None or self.readout.state != STABLE:
            return None
        entry = self._claims.get(leader)
        return None if entry is None or not entry.hold else entry.generation
