"""The news every ESTIMATE carries, and the readout confirmed from it (rules 3 and later; docs/SAFETY.md).

A member keeps, by the member it is about, the latest news of the lowest estimates and of the members
sitting at their IDs (``News``), believes it for a few of its periods after it last advanced, relays
it once per hop, and confirms a leader from it. ``NewsReadout`` is that part of ``Member`` (core/member.py),
in a room of its own: it reads the member's state and writes only the news tables and the readout.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

from . import defaults
from .outputs import NO_LEADER, STABLE, MemberEvent, Readout
from .protocol import Estimate

#: Largest movement (in IDs) over the readout window that still counts as steady. An estimate
#: falling towards a lower leader moves more than this until it is close to its fixed point.
FALL_TOLERANCE = 0.01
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
NEWS_HOPS = defaults.NEWS_HOPS  # read on every piece of news: a module global, not an attribute


class News(NamedTuple):
    """A news table's entry (``_lows``, ``_ceilings``), by the member it is about."""

    value: float  # its estimate (``_lows``); 1.0 if it sat at its ID, else 0.0 (``_ceilings``)
    tick: int  # its member's tick (on the wire: its epoch and ticks)
    hops: int  # from us
    heard_at: int  # our tick when it last advanced
    believed_until: int  # our last tick that believes it by its period (``_belief``)


class Known(NamedTuple):
    """What we know (``_within_reach``) or relay (``_to_relay``, ``_news``): the lowest estimate and the
    lowest ID sitting at its ID, each with its member's tick and its hops; the ESTIMATE's news fields."""

    low: float | None
    low_from: int
    low_tick: int
    low_hops: int
    ceiling: int
    ceiling_tick: int
    ceiling_hops: int


NOTHING_KNOWN = Known(None, 0, 0, 0, 0, 0, 0)
#: How the hot paths make a News or a Known: ``tuple.__new__`` with the values, the named tuple without its
#: Python-level ``__new__`` (0.4 µs against 0.9 µs; several are made for every message and round).
_made = tuple.__new__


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


class NewsReadout:
    """The news tables and the readout of ``Member`` (which holds the state they read)."""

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
            if self.rules.ceiling_is_low:  # its member's x was its ID at that tick: low news as well
                self._note(self._lows, message.ceiling, message.ceiling_tick, message.ceiling_hops + 1,
                           float(message.ceiling))

    def _hear_directly(self, message: Estimate) -> None:
        """Rules 4: a neighbour's own estimate is the latest news about it, so it goes into the news
        tables too: relayed news about it from an earlier tick of its own is then refused by ``_note``
        (a slower path brings older news), whoever relays it, also after the neighbour is gone.
        Without this, a neighbour that has risen stayed low, as hearsay, for staleness ticks."""
        self._note(self._lows, message.id, message.tick, 1, message.x)
        self._note(self._ceilings, message.id, message.tick, 1,
                   1.0 if message.x == message.id and not message.relay else 0.0)

    def _note(self, table: dict[int, News], origin: int, tick: int, hops: int, value: float) -> None:
        if origin == self.member_id or hops > NEWS_HOPS:
            return  # our own news is our own state, never hearsay; news from too far is not taken
        held = table.get(origin)
        if held is None or tick > held.tick:
            period = self._rest if held is None else self.ticks - held.heard_at
            beliefs = self._beliefs
            until = self.ticks + (beliefs[period] if period < len(beliefs) else self.config.staleness_ticks)
            if held is not None and held.believed_until > until and self.rules.belief_kept:
                until = held.believed_until  # rules 9: news that came early says nothing of when the next comes
            table[origin] = _made(News, (value, tick, hops, self.ticks, until))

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

    def _within_reach(self) -> Known:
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
                for origin in [o for o, entry in table.items() if entry.heard_at < forgotten]:
                    del table[origin]
            self._news_noted_since = min([entry.heard_at for table in (self._lows, self._ceilings)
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
        by_period = self.rules.belief_by_period and self.ticks >= self._awake_until
        return None if by_period else self.ticks - self.config.staleness_ticks

    def _counts(self, news: News, since: int | None) -> bool:
        """News noted (advanced) at our tick ``since`` or later; for ``since`` None, news still believed by
        ``_belief``."""
        return news.heard_at >= since if since is not None else self.ticks <= news.believed_until

    def _to_relay(self) -> Known:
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
        ceilings = [(self.member_id, -self.ticks, 0)] if self.x == self.member_id and not self.config.relay else []
        # ``_counts`` written out twice, once for each kind of ``since``: this runs twice a round over every
        # member we hear of, and the call per entry was most of a round's cost.
        if since is None:
            ticks = self.ticks
            lows += [(news.value, origin, -news.tick, news.hops) for origin, news in self._lows.items()
                     if ticks <= news.believed_until]
            ceilings += [(origin, -news.tick, news.hops) for origin, news in self._ceilings.items()
                         if news.value and ticks <= news.believed_until]
        else:
            lows += [(news.value, origin, -news.tick, news.hops) for origin, news in self._lows.items()
                     if news.heard_at >= since]
            ceilings += [(origin, -news.tick, news.hops) for origin, news in self._ceilings.items()
                         if news.value and news.heard_at >= since]
        return lows, ceilings

    @staticmethod
    def _lowest(lows: list[tuple[float, int, int, int]], ceilings: list[tuple[int, int, int]]) \
            -> Known:
        low, low_from, low_tick, low_hops = min(lows)
        ceiling, ceiling_tick, ceiling_hops = min(ceilings) if ceilings else (0, 0, 0)
        return _made(Known, (low, low_from, -low_tick, low_hops, ceiling, -ceiling_tick, ceiling_hops))

    def _news(self) -> Known:
        """What we relay: our ``_known`` (rules 4: ``_to_relay``), except what our own fields already say
        (news about us is our x, our ID and our tick), which is left out (None / 0) so it costs nothing
        on the wire or on disk."""
        relayed = self._to_relay() if self.rules.direct_news else self._known
        low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops = relayed
        if low_from == self.member_id:
            low, low_from, low_tick, low_hops = None, 0, 0, 0
        if ceiling == self.member_id:
            ceiling, ceiling_tick, ceiling_hops = 0, 0, 0
        if self.rules.rises:
            low, low_from, low_tick, low_hops = self._low_slot(low, low_from, low_tick, low_hops, ceiling, ceiling_tick)
        return _made(Known, (low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops))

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
        bar = self._known.ceiling - 1
        since, best = self._believed_since(), None
        for origin, (told, at) in self._told.items():
            news = self._lows.get(origin)
            if told > bar or news is None or news.value <= bar or (best is not None and (at, -origin) <= best[0]):
                continue
            if self._counts(news, since):
                best = ((at, -origin), (news.value, origin, news.tick, news.hops))
        return None if best is None else best[1]

    def _confirmed(self) -> int | None:
        """Rules 3: the candidate, if every estimate within reach is at least it and a member with it as
        its ID sits at its ID within reach (docs/SAFETY.md); else None. Rules 4: the lowest ID within
        reach sitting at its ID, if no estimate within reach is at or below the ID under it: a member
        with a lower ID d holds x <= d, so that is enough, whatever our own estimate or the others'
        still climbing (after a leader left) or falling (towards a lower joiner) on their way."""
        low, ceiling = self._known.low, self._known.ceiling
        if self.rules.direct_news:
            return ceiling if ceiling >= 1 and low is not None and low > ceiling - 1 else None
        candidate = self._candidate(self.x)
        if candidate < 1 or ceiling != candidate or low is None:
            return None
        return candidate if low >= candidate - defaults.READOUT_TOLERANCE else None

    def _compute_readout(self) -> Readout:
        window = self._history
        if len(window) < self._stable_after or (not self.rules.isolation and self.seeds and not self.neighbours):
            return NO_LEADER
        if self.rules.isolation and not self.neighbours and not self.readout.is_leader and \
                self.ticks - self._last_heard_anyone < self.config.isolation_ticks:
            return NO_LEADER  # alone, but maybe only for a moment
        if self.rules.news:
            confirmed = self._confirmed()
            self._confirmations = self._confirmations + 1 if confirmed is not None and \
                confirmed == self._last_confirmed else (1 if confirmed is not None else 0)
            self._last_confirmed = confirmed
            candidate = confirmed if self._confirmations >= CONFIRM_TICKS else None
        else:
            candidate = steady_candidate(window)
        if candidate is None or self.quorum_reason is not None:  # --expect: none named in a minority
            self._quorum_from = None
            return NO_LEADER
        is_leader = self.x == self.member_id == candidate and not self.config.relay
        if is_leader and self.rules.fencing:
            # A rivalled holder yields, to claim again through the gate; a new claim waits at the gate, and
            # under --expect for a majority counted long enough (``_quorum_waited``).
            if self.holding:
                is_leader = not self._rivalled
                self._quorum_from = None
            elif self._claim_gate():
                is_leader = self._quorum_waited()
            else:
                is_leader, self._quorum_from = False, None
        else:
            self._quorum_from = None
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
        if not self.rules.stable_after_staleness:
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
        if self.rules.fencing:
            if new.is_leader and not self.holding:
                self._claim(events)
            elif not new.is_leader and self.holding and self.config.work_lease_ticks is None:
                self._release(events)
        if not new.is_leader:
            self.waiting_for = self.waiting_for if new.leader == self.member_id else ()
        events.append(MemberEvent("leader-changed", {
            "old_leader": old.leader, "leader": new.leader, "state": new.state, "is_leader": new.is_leader,
            "tick": self.ticks, **({"generation": self.generation} if new.is_leader and self.rules.fencing else {}),
        }))
        return events
