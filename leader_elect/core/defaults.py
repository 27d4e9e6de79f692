"""Every default of a member and the readout rule, written once.

The member's config (``member.MemberConfig``), the daemon's settings, the launcher, the tuner
and the CLI all read their defaults here, so a default changed here changes everywhere.
Why these values: docs/OPERATIONS.md ("Defaults").
"""

from __future__ import annotations

import math

TICK_MS = 10.0  # one round of the law
#: A member further behind its ticks than this (suspended, overloaded) skips the ones it missed rather
#: than run them in a burst (the daemon, and the virtual network as it does).
MAX_LAG_TICKS = 5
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
#: A member at rest (its estimate and its neighbours' still, its readout stable: member.py, ``pace``)
#: runs a round only every REST_TICKS ticks, as etcd's leader heartbeats only every 100 ms: idle CPU
#: falls about as much, and every timer still counts ticks, so failure detection is as fast.
REST_TICKS = 5
#: At rest a neighbour must still be heard at least this many times within staleness: rest is
#: shortened (down to 1, no rest) when staleness is short (``rest_ticks_for``).
REST_HEARD_PER_STALENESS = 5
#: A round moving the estimate by at most this (IDs) is calm; REST_CALM_ROUNDS calm rounds in a row
#: with a stable readout make a member rest. A neighbour's estimate moving by more than REST_WAKE_MOVE
#: between two of its messages (a climb moves it by at least the excitation's base, 3e-4) wakes it.
REST_MOVE = 1e-5
REST_WAKE_MOVE = 1e-4
REST_CALM_ROUNDS = 10
#: A daemon whose tick ran this many ticks late (its process waited for a CPU) is overloaded for
#: OVERLOAD_HOLD_S after: its elections awake only to follow moving estimates (``Member.following``) run
#: at their rest meanwhile, so that the CPU goes to the elections that elect (``Elections.overloaded``).
OVERLOAD_LAG_TICKS = 1
OVERLOAD_HOLD_S = 1.0
#: A member sends an ESTIMATE every round, so its ticks as heard advance by 1, or by its rest: any
#: other step means messages were lost (or duplicated, or reordered). A member that sees one does not
#: rest for this many ticks, so that a lossy link is never also a quiet one (at rest, five messages
#: lost in a row would drop a live neighbour; awake, it takes twenty-five).
REST_AFTER_LOSS_TICKS = 6000


def rest_ticks_for(staleness_ticks: int) -> int:
    """Ticks between rounds at rest for that staleness: REST_TICKS, or fewer so that a resting neighbour
    is still heard REST_HEARD_PER_STALENESS times before it would be dropped."""
    return max(1, min(REST_TICKS, staleness_ticks // REST_HEARD_PER_STALENESS))


#: A member's links to its neighbours (the daemon's DEALERs) send ZMTP PINGs, PEER_HEARTBEAT_PINGS times in
#: PEER_HEARTBEAT_SHARE of the failure detection, and close a link whose far end has not answered for that
#: share: a neighbour that went silent (a stopped process, a dead host, a cut link) is dropped then, within
#: one more PING interval, as a lost link (``Member.link_lost``), rather than after the whole staleness
#: (node/transport.py). The share is the command's lease (LEASE_OF_STALENESS): a stalled leader's command is
#: dead by the time its neighbours can drop it. One PING a timeout: a PING wakes the I/O threads at both
#: ends, and a resting member of three neighbours paid about 0.2% of a core for one every 100 ms, 0.4% for
#: one every 62 ms and 0.6% for one every 31 ms (idle_cpu.members_row, one sitting; idle is 2.2-2.6%).
PEER_HEARTBEAT_SHARE = 0.4
PEER_HEARTBEAT_PINGS = 1


def peer_heartbeat_ms(detect_ms: float) -> tuple[int, int]:
    """(the PING interval, the timeout) in whole milliseconds of the heartbeats on a member's links to its
    neighbours, for a failure detection (``staleness_ticks`` in ms) of ``detect_ms``: 100 and 100 at 250 ms."""
    timeout = max(1, round(detect_ms * PEER_HEARTBEAT_SHARE))
    return max(1, timeout // PEER_HEARTBEAT_PINGS), timeout


#: A `run` member's lease on its command (the supervisor kills it unless renewed within the lease), as a
#: fraction of failure detection: a stalled leader's command is dead by the time its neighbours can drop
#: it (PEER_HEARTBEAT_SHARE), and the next leader, which waits for the old claim's hold (the lease, a rest
#: and a margin) after the old leader's news stopped, is not slowed beyond a kill -9's failover
#: (docs/SAFETY.md).
LEASE_OF_STALENESS = 0.4
#: The fewest rounds at rest that a lease must span: the member renews at each round, and one late
#: round under load must not cost the leader its command.
LEASE_MIN_RESTS = 2


def lease_ticks_for(staleness_ticks: int) -> int:
    """The default lease of a `run` member's command, in ticks."""
    return max(1, round(staleness_ticks * LEASE_OF_STALENESS))


#: The farthest, in hops, that the readout's confirmation news travels (docs/SAFETY.md): a member
#: farther than this from the leader cannot confirm it, so this bounds the diameter served.
NEWS_HOPS = 64

#: The readout's candidate leader is floor(x + READOUT_TOLERANCE): an estimate that settled a
#: rounding error below an integer ID still names that ID.
READOUT_TOLERANCE = 1e-9

#: Seconds between the DNS lookups of ``--peers-dns`` (node/discovery.py): members that come and go are
#: found within this, and a resolver is asked a few times a minute per member.
PEERS_DNS_EVERY_S = 5.0


def candidate(x: float) -> int:
    """The leader an estimate names, before the readout's steadiness checks."""
    return math.floor(x + READOUT_TOLERANCE)
