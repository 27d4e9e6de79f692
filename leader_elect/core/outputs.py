"""What a member gives back: its readout and the ``Step`` of each input (the output contract)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

from .protocol import Message

STABLE = "stable"
ELECTING = "electing"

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
