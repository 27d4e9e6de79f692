"""The behaviour revisions, as one table of named switches.

A member runs the rules of one revision (``MemberConfig.rules``), and a recording names the revision it
was made with, so that replay runs it by the same rules. Each revision added or changed one thing; the
member reads each as a named switch (``self.rules.news``), not as a number to compare. Why each exists:
docs/SAFETY.md and docs/RECORDING.md ("Behaviour revisions").

What the older revisions did instead: rules 1-2 (protocol v1) said `stable` after a steady ``window``
(``news.steady_candidate``). Rules 3 confirmed floor(x + 1e-9) (``defaults.candidate``) once it sat at
its ID and no estimate known was below it; hearsay older than a neighbour's own estimate was taken, and
the lowest of all news believed was relayed. Rules 4 believed news for ``staleness_ticks`` after it last
advanced, whatever its period. Rules 3-5: a member that joined or changed its ID waited a full
``window`` of rounds before it could say `stable`. Rules 3-6: a ceiling was not also low news, and the
``low`` slot carried only the lowest news that had arrived (or nothing). Rules 1-7 had no claims. Rules 5-8
believed news from each advance for its own period only, so an advance that came early (the period was 0
when two copies arrived in one round) cut short what the one before had promised. Rules 1-9 greeted only
a neighbour that had said HELLO asking for a reply, so a neighbour that dropped us and heard us again
resumed its estimates without a word, and the ticks it had sent us none of looked like lost messages.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Every revision, oldest first; recordings made before revisions were named are rules 1.
RULES = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
CURRENT_RULES = 10

#: The revision each switch came in with (it is on in that revision and every later one).
SWITCHES: dict[str, int] = {
    # 2: a member still listening says HELLO to its neighbours every tick (so they do not expire it);
    #    alone, it says `stable` only after isolation_ticks of silence (rules 1: never with seeds).
    "listening_hellos": 2,
    "isolation": 2,
    # 3: the readout confirms a leader from the news every ESTIMATE carries (protocol v3 and later).
    "news": 3,
    # 4: a neighbour's own estimate is news about it, the news relayed is what is believed (not the
    #    lowest of all), and the readout reads the ceiling.
    "direct_news": 4,
    # 5: news is believed for a few of its own periods after it last advanced (not a fixed staleness).
    "belief_by_period": 5,
    # 6: a member that joined or changed its ID may say `stable` after staleness_ticks rounds, not a window.
    "stable_after_staleness": 6,
    # 7: a ceiling is low news too, and a `low` slot with nothing new carries a rise.
    "ceiling_is_low": 7,
    "rises": 7,
    # 8: fencing: claims, generations, the claim gate, resume and work-stopped (docs/SAFETY.md).
    "fencing": 8,
    # 9: an advance of news never shortens its belief (two copies in one round had cut it to the least).
    "belief_kept": 9,
    # 10: a neighbour added on anything but its HELLO is greeted (a HELLO back), and a HELLO from a neighbour
    #     starts its ticks as heard anew: a neighbour that had dropped us sent us nothing meanwhile, and
    #     those ticks are not lost messages (which keep a member awake REST_AFTER_LOSS_TICKS).
    "greetings": 10,
}


@dataclass(frozen=True, slots=True)
class Rules:
    """The switches of one revision (``rules_of``)."""

    number: int
    listening_hellos: bool
    isolation: bool
    news: bool
    direct_news: bool
    belief_by_period: bool
    stable_after_staleness: bool
    ceiling_is_low: bool
    rises: bool
    fencing: bool
    belief_kept: bool
    greetings: bool


def rules_of(number: int) -> Rules:
    """The switches of revision ``number``; ValueError for one that does not exist."""
    if number not in RULES:
        raise ValueError(f"rules must be one of {RULES}, got {number!r}")
    return Rules(number, **{name: number >= since for name, since in SWITCHES.items()})
