"""Every default of a member and the readout rule, written once.

The member's config (``member.MemberConfig``), the daemon's settings, the launcher, the tuner
and the CLI all read their defaults here, so a default changed here changes everywhere.
Why these values: docs/OPERATIONS.md ("Defaults").
"""

from __future__ import annotations

import math

TICK_MS = 10.0  # one round of the law
KAPPA = 0.9  # k_i = kappa / |N_i|, in (0, 1] (paper eq. inq.ki_1)
MU = 0.5  # the lower clip of every estimate
STALENESS_TICKS = 25  # a neighbour silent this long is dropped
WINDOW = 40  # ticks a member runs before its readout may say stable; rules 1-2: the steadiness window
HELLO_EVERY = 20  # ticks between HELLOs to seeds that are not neighbours
LISTEN_TICKS = 40  # ticks a new member listens before it starts at its own ID (quiet join)
#: Ticks a member that hears nobody waits before it names itself leader (unless it already led).
#: Longer than staleness + window: a lossy link's TCP retransmission backoff can silence a live
#: neighbour for a second or two, and a member must not take that for being cut off.
ISOLATION_TICKS = 300
#: The farthest, in hops, that the readout's confirmation news travels (docs/SAFETY.md): a member
#: farther than this from the leader cannot confirm it, so this bounds the diameter served.
NEWS_HOPS = 64

#: The readout's candidate leader is floor(x + READOUT_TOLERANCE): an estimate that settled a
#: rounding error below an integer ID still names that ID.
READOUT_TOLERANCE = 1e-9


def candidate(x: float) -> int:
    """The leader an estimate names, before the readout's steadiness checks."""
    return math.floor(x + READOUT_TOLERANCE)
