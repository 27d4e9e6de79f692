"""Wire protocol v5: versioned frames with a strict decoder (docs/PROTOCOL.md).

A daemon takes part in one or more named elections over one set of links (core/elections.py). What
its members of every election send one neighbour in one round travels as one ESTIMATES frame:

    [ b"LE/5" b"E" ENDPOINT_LENGTH (u16) ENDPOINT (UTF-8) SECTIONS ]

SECTIONS is zero or more (kind u8, length u16, payload). Kind 1, ELECTION, is one election's estimate
(``ELECTION_*`` below): its name, the eleven fields of the member's ESTIMATE, whether the sender only
relays that election, and the claims it relays (the fencing news of docs/SAFETY.md). A member skips
the kinds it does not know, so what later features add travels as sections of their own kinds
without a new version. Kind 2, MEMBERSHIP, is the membership digest of ``--expect`` (once per frame:
it is the daemon's, not an election's; core/membership.py).

Every other message is three ZeroMQ frames:

    [ b"LE/5", TYPE (ASCII), BODY (UTF-8 JSON object) ]

HELLO and BYE name the sender's ID in each of its elections (``Greeting``, ``Farewell``), ADVERT and
the control requests the election they are about (``election``, "default" when left out).

Inside a daemon each election is one ``Member`` that speaks the messages of one election (``Hello``,
``Estimate``, ``Advert``, ``Bye``): what the recording keeps and replay feeds. ``member_messages``
splits a wire message into them and core/elections.py merges them back; ``encode`` of a member's own
message sends it in the default election.

Why the estimate is binary: a member decodes one per neighbour per round, and after a rest
the JSON path ran cold, ten times slower than warm (profiled); one frame also halves the socket
calls per message. Members of protocol v1 to v4 (``LE/1`` .. ``LE/4``) are refused
with the reason ``version``; replay of recordings made with raw frames still decodes them (``legacy``).

Decoding is strict: exact frame count, tag and type; size limits; a JSON object
with exactly the expected fields, of the expected types, finite and in range.
Anything else raises ``ProtocolError`` with a short reason that the daemon counts
and logs; a rejected frame never reaches the member state machine.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Callable

from .wire import (
    DEFAULT_ELECTION,
    MAX_ELECTION_CHARS,
    MAX_ELECTIONS,
    MAX_ENDPOINT_CHARS,
    MAX_HOPS,
    MAX_ID,
    TAG,
    TAG_V1,
    TAG_V2,
    JoinElectionRequest,
    LeaderRequest,
    LeaveElectionRequest,
    Message,
    ProtocolError,
    Reply,
    SetIdRequest,
    StatusRequest,
    StepDownRequest,
    WatchRequest,
    body_json,
    check_election,
    check_endpoint,
    check_id,
    check_integer,
    field_names,
    from_fields,
    json_body_of,
)

#: The start of an ESTIMATES frame: the tag and the type code.
ESTIMATE_HEAD = TAG + b"E"
ENDPOINT_LENGTH = struct.Struct("<H")
#: A section's head: its kind and the length of its payload.
SECTION_HEAD = struct.Struct("<BH")
#: Section kind 1, ELECTION: the name's length (u8) and UTF-8, then ``ELECTION_FIELDS``: the member's
#: ESTIMATE (id, tick, x, low present (0 or 1), low (0.0 when absent), low_from, low_tick, low_hops,
#: ceiling, ceiling_tick, ceiling_hops), flags (bit 0: the sender only relays this election), the
#: highest generation heard of and the number of claims; then each claim (``CLAIM_FIELDS``: origin,
#: its tick, hops, its generation, hold ticks, 0 once released). Little-endian, no padding.
SECTION_ELECTION = 1
#: Section kind 2, MEMBERSHIP (``--expect``; docs/SAFETY.md, "Partition-safe when asked"), at most one a
#: frame: ``MEMBERSHIP_HEAD`` (the sender's expect, the number of entries), then each entry
#: (``MEMBER_FIELDS``: a member's key, from its endpoint; its tick; hops from the sender).
SECTION_MEMBERSHIP = 2
MEMBERSHIP_HEAD = struct.Struct("<HH")
MEMBER_FIELDS = struct.Struct("<QQH")
#: The largest ``--expect``; a digest holds at most one entry more (a count above expect is seen).
MAX_EXPECT = 1024
MAX_MEMBER_ENTRIES = MAX_EXPECT + 1
NAME_LENGTH = struct.Struct("<B")
ESTIMATE_FIELDS = struct.Struct("<QQdBdQQHQQH")
ELECTION_FIELDS = struct.Struct("<QQdBdQQHQQHBQB")
CLAIM_FIELDS = struct.Struct("<QQHQH")
FLAG_RELAY = 1
#: At most this many claims in one election's section: a connected component has one holder, two in a handover.
MAX_CLAIMS = 8
MAX_HOLD_TICKS = 65535


# --- peer messages -----------------------------------------------------------

@dataclass(frozen=True)
class Hello(Message):
    """I am member ``id`` at ``endpoint``; ``reply`` asks the receiver to say hello back."""

    id: int
    endpoint: str
    reply: bool
    type: ClassVar[bytes] = b"HELLO"
    peer: ClassVar[bool] = True


@dataclass(frozen=True)
class Estimate(Message):
    """My estimate ``x`` after my tick ``tick``, and the freshest news I relay: ``low``, the lowest
    estimate I know of (None: it is mine), held by member ``low_from`` at its tick ``low_tick``,
    ``low_hops`` hops from me; ``ceiling``, the lowest ID I know of whose member's estimate sits at
    that ID (0: none, or mine), as of that member's tick ``ceiling_tick``, ``ceiling_hops`` hops from me. The
    readout confirms a leader with them (docs/SAFETY.md)."""

    id: int
    endpoint: str
    tick: int
    x: float
    low: float | None = None
    low_from: int = 0
    low_tick: int = 0
    low_hops: int = 0
    ceiling: int = 0
    ceiling_tick: int = 0
    ceiling_hops: int = 0
    type: ClassVar[bytes] = b"ESTIMATE"
    peer: ClassVar[bool] = True
    #: Rules 8 (docs/SAFETY.md, "Fencing"): the highest generation the sender has heard of, and the claims
    #: it relays (``Claim``). Not dataclass fields: an ESTIMATE that carries none has only the eleven
    #: fields in its instance dict, as before, so recordings of earlier rules replay bit for bit.
    generation: ClassVar[int] = 0
    claims: ClassVar[tuple[Claim, ...]] = ()
    #: The sender only relays this election (``MemberConfig.relay``): it never sits at its ID, so its
    #: estimate is never news of a candidate at its ID. Set only on a relay's estimates, as the claims are.
    relay: ClassVar[bool] = False

    @staticmethod
    def of(*values: Any) -> Estimate:
        """An ESTIMATE of values already checked (decoded, or a member's own), all eleven, in field order.
        The same object as ``Estimate(*values)``, made without the frozen dataclass's one setattr call
        per field, which was a third of decoding one: members make one per neighbour per round. Its body
        is generated from the fields (``_estimate_maker``): a store per field, twice as fast as a zip."""
        return _make_estimate(*values)

    def fenced(self, generation: int, claims: tuple[Claim, ...]) -> Estimate:
        """This ESTIMATE carrying the claims section (itself when there is nothing to carry)."""
        if generation or claims:
            self.__dict__["generation"] = generation
            self.__dict__["claims"] = claims
        return self

    def relayed(self) -> Estimate:
        """This ESTIMATE marked as a relay's."""
        self.__dict__["relay"] = True
        return self

    def body(self) -> dict[str, Any]:  # the fields, and the claims section when there is one
        return dict(self.__dict__)

    def __eq__(self, other: object) -> bool:  # the instance dict: the fields and the claims section
        return type(other) is Estimate and vars(self) == vars(other)

    def __hash__(self) -> int:
        return hash(tuple(vars(self).values()))


class Claim(NamedTuple):
    """A member's claim to the leader's work, as relayed (docs/SAFETY.md, "Fencing"): ``origin`` at its
    tick ``tick``, ``hops`` from the sender, under generation ``generation``; ``hold`` > 0 while it may
    hold the work, which is believed for ``hold`` ticks after its news last advanced (its lease, its rest
    and a margin); 0 once it has released."""

    origin: int
    tick: int
    hops: int
    generation: int
    hold: int


@dataclass(frozen=True)
class EstimateV1(Message):
    """The ESTIMATE of protocol v1 (``LE/1``), without the confirmation fields: what members of rules
    1 and 2 sent. Only replay of their recordings decodes it; members on the wire refuse LE/1."""

    id: int
    endpoint: str
    tick: int
    x: float
    type: ClassVar[bytes] = b"ESTIMATE"
    peer: ClassVar[bool] = True


@dataclass(frozen=True)
class Advert(Message):
    """Member ``origin`` advertises ``value`` (for example its service address); sent by the leader
    and relayed by every member that reads ``origin`` as its stable leader."""

    id: int
    endpoint: str
    origin: int
    value: str
    type: ClassVar[bytes] = b"ADVERT"
    peer: ClassVar[bool] = True


@dataclass(frozen=True)
class Bye(Message):
    """I am leaving: drop me now rather than after the staleness timeout."""

    id: int
    endpoint: str
    type: ClassVar[bytes] = b"BYE"
    peer: ClassVar[bool] = True


# --- control requests and replies ----------------------------------------------

@dataclass(frozen=True)
class Greeting(Message):
    """HELLO on the wire: I am at ``endpoint``, with ``elections`` (name -> my ID in it); ``reply`` asks the
    receiver to greet back. Each of the receiver's elections named here hears a ``Hello``."""

    endpoint: str
    reply: bool
    elections: dict[str, int]
    type: ClassVar[bytes] = b"HELLO"
    peer: ClassVar[bool] = True


@dataclass(frozen=True)
class Farewell(Message):
    """BYE on the wire: I leave ``elections`` (name -> my ID in it; every one of them when I stop)."""

    endpoint: str
    elections: dict[str, int]
    type: ClassVar[bytes] = b"BYE"
    peer: ClassVar[bool] = True


@dataclass(frozen=True)
class ElectionAdvert(Message):
    """ADVERT on the wire: an ``Advert`` of election ``election``."""

    election: str
    id: int
    endpoint: str
    origin: int
    value: str
    type: ClassVar[bytes] = b"ADVERT"
    peer: ClassVar[bool] = True


class Digest(NamedTuple):
    """A MEMBERSHIP section: the sender's ``expect`` and the members it has fresh news of, (key, tick, hops)
    (core/membership.py)."""

    expect: int
    entries: tuple[tuple[int, int, int], ...]


@dataclass(frozen=True)
class Estimates(Message):
    """ESTIMATES on the wire: the sender's estimate in each of its elections, (name, ``Estimate``) in
    order, all from ``endpoint``: one frame per neighbour per round, whatever the number of elections;
    ``members``, its membership digest when it runs with ``--expect``."""

    endpoint: str
    elections: tuple[tuple[str, Estimate], ...]
    members: Digest | None = None
    type: ClassVar[bytes] = b"ESTIMATES"
    peer: ClassVar[bool] = True


_ESTIMATE_FIELD_NAMES = field_names(Estimate)


def _estimate_maker() -> Any:
    """``Estimate.of``'s body: ``made = new(Estimate)``, then one store into its instance dict per field, in
    field order (generated from the fields, as dataclasses generate ``__init__``)."""
    names = _ESTIMATE_FIELD_NAMES
    assert all(name.isidentifier() for name in names)
    stores = "; ".join(f"d[{name!r}] = {name}" for name in names)
    source = f"def make({', '.join(names)}):\n    made = new(Estimate); d = made.__dict__; {stores}\n    return made\n"
    scope: dict[str, Any] = {"new": object.__new__, "Estimate": Estimate}
    exec(source, scope)  # noqa: S102 - the field names of our own dataclass
    return scope["make"]


_make_estimate = _estimate_maker()

#: The messages of one election, as members speak them and recordings keep them, and the control messages.
MESSAGE_TYPES: dict[bytes, type[Message]] = {
    cls.type: cls for cls in (Hello, Estimate, Advert, Bye, LeaderRequest, StatusRequest, SetIdRequest, StepDownRequest,
                              WatchRequest, JoinElectionRequest, LeaveElectionRequest, Reply)
}
_WIRE_PEER = (Greeting, Farewell, ElectionAdvert, Estimates)
#: What three frames decode to on the wire: the peer messages of protocol v5 and the control messages.
WIRE_TYPES: dict[bytes, type[Message]] = {
    **{kind: cls for kind, cls in MESSAGE_TYPES.items() if not cls.peer},
    **{cls.type: cls for cls in (Greeting, Farewell, ElectionAdvert)},
}


def message_type(kind: bytes, legacy: bool = False) -> type[Message] | None:
    """The class of a message type; ``legacy``: as protocol v1 had it (replay of old recordings)."""
    if legacy and kind == EstimateV1.type:
        return EstimateV1
    return MESSAGE_TYPES.get(kind)


def encode(message: Message) -> list[bytes]:
    """A wire message's frames; a member's own peer message (``Hello``, ``Estimate``...) is sent as its
    wire message in the default election (``wire_of``)."""
    kind = type(message)
    if kind is Estimates:
        return [encode_estimates(message)]  # type: ignore[arg-type]
    if message.peer and kind not in _WIRE_PEER:
        return encode(wire_of(DEFAULT_ELECTION, message))
    return [TAG, message.type, body_json(message)]


def encode_estimates(message: Estimates) -> bytes:
    """An ESTIMATES frame (docs/PROTOCOL.md, "ESTIMATES")."""
    endpoint = message.endpoint.encode()
    parts = [ESTIMATE_HEAD, ENDPOINT_LENGTH.pack(len(endpoint)), endpoint]
    for name, estimate in message.elections:
        payload = election_section(name, estimate)
        parts += (SECTION_HEAD.pack(SECTION_ELECTION, len(payload)), payload)
    if message.members is not None:
        expect, entries = message.members
        payload = MEMBERSHIP_HEAD.pack(expect, len(entries)) + b"".join([MEMBER_FIELDS.pack(*e) for e in entries])
        parts += (SECTION_HEAD.pack(SECTION_MEMBERSHIP, len(payload)), payload)
    return b"".join(parts)


def election_section(name: str, m: Estimate) -> bytes:
    """One election's section payload: its name, the estimate's fields, the flags and the claims."""
    raw = name.encode()
    low = m.low
    claims = m.claims
    payload = NAME_LENGTH.pack(len(raw)) + raw + ELECTION_FIELDS.pack(
        m.id, m.tick, m.x, low is not None, 0.0 if low is None else low, m.low_from, m.low_tick, m.low_hops,
        m.ceiling, m.ceiling_tick, m.ceiling_hops, FLAG_RELAY if m.relay else 0, m.generation, len(claims))
    if claims:
        payload += b"".join([CLAIM_FIELDS.pack(*claim) for claim in claims])
    return payload


def wire_of(election: str, message: Message) -> Message:
    """A member's peer message of ``election`` as it goes on the wire (alone; core/elections.py merges
    several elections' into one)."""
    kind = type(message)
    if kind is Estimate:
        return Estimates(message.endpoint, ((election, message),))  # type: ignore[arg-type, attr-defined]
    if kind is Hello:
        return Greeting(message.endpoint, message.reply, {election: message.id})  # type: ignore[attr-defined]
    if kind is Bye:
        return Farewell(message.endpoint, {election: message.id})  # type: ignore[attr-defined]
    if kind is Advert:
        return ElectionAdvert(election, message.id, message.endpoint, message.origin, message.value)  # type: ignore[attr-defined]
    raise TypeError(f"{kind.__name__} is not a member's peer message")


def member_messages(message: Message) -> list[tuple[str, Message]]:
    """A wire peer message as the messages of each election it speaks for, (election, message) in order:
    what each election's ``Member`` receives."""
    kind = type(message)
    if kind is Estimates:
        return list(message.elections)  # type: ignore[attr-defined]
    if kind is Greeting:
        return [(name, Hello(id_, message.endpoint, message.reply))  # type: ignore[attr-defined]
                for name, id_ in message.elections.items()]  # type: ignore[attr-defined]
    if kind is Farewell:
        return [(name, Bye(id_, message.endpoint)) for name, id_ in message.elections.items()]  # type: ignore[attr-defined]
    if kind is ElectionAdvert:
        m: ElectionAdvert = message  # type: ignore[assignment]
        return [(m.election, Advert(m.id, m.endpoint, m.origin, m.value))]
    raise TypeError(f"{kind.__name__} is not a wire peer message")


def encode_sends(sends: list[tuple[str, Message]]) -> list[tuple[str, Message, list[bytes]]]:
    """A step's sends with their frames; a message sent to several endpoints (a tick's estimate goes
    to every neighbour) is encoded once."""
    encoded: dict[int, list[bytes]] = {}
    result = []
    for endpoint, message in sends:
        frames = encoded.get(id(message))
        if frames is None:
            frames = encoded[id(message)] = encode(message)
        result.append((endpoint, message, frames))
    return result


def decode(frames: list[bytes], legacy: bool = False) -> Message:
    """Frames -> Message, or ProtocolError. Never trusts anything from the network. ``legacy``
    (replay of a recording of raw frames made under protocol v1 or v2): also take LE/1 frames, as
    v1 messages, and LE/2 frames, whose ESTIMATE was three frames of JSON, as the member messages they were."""
    if len(frames) == 1:
        return decode_estimates(frames[0])
    if len(frames) != 3:
        raise ProtocolError("frame-count", f"{len(frames)} frames, expected 1 (ESTIMATES) or 3")
    tag, kind, raw = frames
    if tag != TAG and not (legacy and tag in (TAG_V1, TAG_V2)):
        raise ProtocolError("version", repr(bytes(tag[:16])))
    cls = WIRE_TYPES.get(bytes(kind)) if tag == TAG else message_type(bytes(kind), legacy=tag == TAG_V1)
    if cls is None:
        if tag == TAG and bytes(kind) == b"ESTIMATE":
            raise ProtocolError("frame-count", "an ESTIMATES message of protocol v5 is one binary frame")
        raise ProtocolError("type", repr(bytes(kind[:16])))
    body = json_body_of(raw)
    return from_body(cls, body)


_ENDPOINT_AT = len(ESTIMATE_HEAD) + ENDPOINT_LENGTH.size
_SECTION_BYTES = SECTION_HEAD.size + NAME_LENGTH.size + MAX_ELECTION_CHARS + ELECTION_FIELDS.size + \
    MAX_CLAIMS * CLAIM_FIELDS.size
_MEMBERSHIP_BYTES = SECTION_HEAD.size + MEMBERSHIP_HEAD.size + MAX_MEMBER_ENTRIES * MEMBER_FIELDS.size
#: UTF-8: at most 4 bytes a character; then a section of each election and the membership, and as much
#: for what a later release adds in sections of other kinds. A member's socket takes messages this large
#: (node/transport.py): the largest frame a member of this release sends is about half of it.
MAX_ESTIMATES_BYTES = _ENDPOINT_AT + 4 * MAX_ENDPOINT_CHARS + 2 * (MAX_ELECTIONS * _SECTION_BYTES + _MEMBERSHIP_BYTES)
_NO_LOW = bytes(8)
_LOW_AT = struct.calcsize("<QQdB")  # in ELECTION_FIELDS


#: Endpoints and election names that passed their checks, by their bytes: a member's neighbours send the
#: same ones every round, and decoding and checking them again was a fifth of decoding an ESTIMATES.
#: Bounded (MAX_CHECKED_KEPT): emptied when full, as names come and go.
_checked_endpoints: dict[bytes, str] = {}
_checked_names: dict[bytes, str] = {}
MAX_CHECKED_KEPT = 4096


def _checked_text(kept: dict[bytes, str], raw: bytes, reason: str, check: Callable[[str], str]) -> str:
    """``raw`` as UTF-8 text that passed ``check`` (ProtocolError ``reason`` if it is not UTF-8), from ``kept``
    when it was checked before."""
    value = kept.get(raw)
    if value is None:
        try:
            value = check(raw.decode("utf-8"))
        except UnicodeDecodeError as error:
            raise ProtocolError(reason, str(error)[:80]) from None
        if len(kept) >= MAX_CHECKED_KEPT:
            kept.clear()
        kept[raw] = value
    return value


def decode_estimates(frame: bytes) -> Estimates:
    """An ESTIMATES frame -> Estimates, or ProtocolError: each election's estimate with the same checks as
    every other message (``from_fields`` gives the reason of a refusal), sections of kinds this release
    does not know skipped."""
    frame = bytes(frame)
    if not frame.startswith(ESTIMATE_HEAD):
        if frame[:3] == b"LE/" and frame[:4] != TAG:
            raise ProtocolError("version", repr(frame[:16]))
        raise ProtocolError("frame-count", f"1 frame that is not an ESTIMATES: {frame[:16]!r}")
    if not _ENDPOINT_AT <= len(frame) <= MAX_ESTIMATES_BYTES:
        raise ProtocolError("size", f"an ESTIMATES of {len(frame)} bytes, expected {_ENDPOINT_AT} to "
                                    f"{MAX_ESTIMATES_BYTES}")
    (length,) = ENDPOINT_LENGTH.unpack_from(frame, len(ESTIMATE_HEAD))
    at = _ENDPOINT_AT + length
    if at > len(frame) or length > 4 * MAX_ENDPOINT_CHARS:
        raise ProtocolError("size", f"an endpoint of {length} bytes in an ESTIMATES of {len(frame)}")
    endpoint = _checked_text(_checked_endpoints, frame[_ENDPOINT_AT:at], "endpoint", check_endpoint)
    elections: list[tuple[str, Estimate]] = []
    members = None
    end = len(frame)
    while at < end:
        if at + SECTION_HEAD.size > end:
            raise ProtocolError("section", f"{end - at} bytes left, less than a section's head")
        kind, size = SECTION_HEAD.unpack_from(frame, at)
        at += SECTION_HEAD.size
        if at + size > end:
            raise ProtocolError("section", f"section {kind} of {size} bytes, {end - at} left")
        if kind == SECTION_ELECTION:
            if len(elections) == MAX_ELECTIONS:
                raise ProtocolError("elections", f"more than {MAX_ELECTIONS} elections")
            elections.append(_election(frame[at:at + size], endpoint))
        elif kind == SECTION_MEMBERSHIP:
            if members is not None:
                raise ProtocolError("membership", "two MEMBERSHIP sections")
            members = _membership(frame[at:at + size])
        at += size
    if len({name for name, _ in elections}) != len(elections):
        raise ProtocolError("elections", "an election named twice")
    return Estimates(endpoint, tuple(elections), members)


def _membership(payload: bytes) -> Digest:
    """A MEMBERSHIP section -> Digest, or ProtocolError (reason ``membership``)."""
    if len(payload) < MEMBERSHIP_HEAD.size:
        raise ProtocolError("membership", f"a MEMBERSHIP section of {len(payload)} bytes")
    expect, count = MEMBERSHIP_HEAD.unpack_from(payload)
    if not 1 <= expect <= MAX_EXPECT or count > MAX_MEMBER_ENTRIES or \
            len(payload) != MEMBERSHIP_HEAD.size + count * MEMBER_FIELDS.size:
        raise ProtocolError("membership", f"expect {expect}, {count} entries in {len(payload)} bytes (expect 1 to "
                                          f"{MAX_EXPECT}, at most {MAX_MEMBER_ENTRIES} entries)")
    entries = tuple(MEMBER_FIELDS.iter_unpack(payload[MEMBERSHIP_HEAD.size:]))
    if not all(key and tick <= MAX_ID and hops <= MAX_HOPS for key, tick, hops in entries) or \
            len({key for key, _, _ in entries}) != count:
        raise ProtocolError("membership", "an entry of key 0, out of range, or named twice")
    return Digest(expect, entries)


def _election(payload: bytes, endpoint: str) -> tuple[str, Estimate]:
    """One ELECTION section -> (name, the member's Estimate), or ProtocolError."""
    if not payload or len(payload) < NAME_LENGTH.size + payload[0] + ELECTION_FIELDS.size:
        raise ProtocolError("section", f"an ELECTION section of {len(payload)} bytes")
    name_end = NAME_LENGTH.size + payload[0]
    name = _checked_text(_checked_names, payload[NAME_LENGTH.size:name_end], "election", check_election)
    id_, tick, x, has_low, low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops, flags, \
        generation, count = ELECTION_FIELDS.unpack_from(payload, name_end)
    claims_at = name_end + ELECTION_FIELDS.size
    if count > MAX_CLAIMS or len(payload) != claims_at + count * CLAIM_FIELDS.size:
        raise ProtocolError("claims", f"{count} claims in {len(payload) - claims_at} bytes (at most {MAX_CLAIMS})")
    if flags & ~FLAG_RELAY:
        raise ProtocolError("flags", f"unknown flags {flags:#x}")
    claims = tuple(CLAIM_FIELDS.iter_unpack(payload[claims_at:])) if count else ()  # plain tuples: a Claim's fields
    if not _claims_in_range(generation, claims):
        generation, claims = _checked_claims(generation, claims)
    if has_low == 0 and payload[name_end + _LOW_AT:name_end + _LOW_AT + 8] == _NO_LOW:
        low = None
    elif has_low != 1:
        raise ProtocolError("low", f"low present is {has_low}, expected 0 (with low 0.0) or 1")
    # Unsigned fields: only the upper bounds are left to check.
    if 1 <= id_ <= MAX_ID and tick <= MAX_ID and low_tick <= MAX_ID and ceiling_tick <= MAX_ID and \
            low_from <= MAX_ID and ceiling <= MAX_ID and low_hops <= MAX_HOPS and ceiling_hops <= MAX_HOPS and \
            math.isfinite(x) and (low is None or math.isfinite(low)):
        estimate = Estimate.of(id_, endpoint, tick, x, low, low_from, low_tick, low_hops, ceiling, ceiling_tick,
                               ceiling_hops).fenced(generation, claims)
        return name, estimate.relayed() if flags & FLAG_RELAY else estimate
    body = {"id": id_, "endpoint": endpoint, "tick": tick, "x": x, "low": low, "low_from": low_from,
            "low_tick": low_tick, "low_hops": low_hops, "ceiling": ceiling, "ceiling_tick": ceiling_tick,
            "ceiling_hops": ceiling_hops}
    from_fields(Estimate, body)  # raises: the precise reason
    raise AssertionError("unreachable")  # pragma: no cover


def _claims_in_range(generation: int, claims: tuple[tuple[int, ...], ...]) -> bool:
    """Unsigned fields of the wire, hold in its 16 bits: only the upper bounds (and an origin of 0) are left
    to check, in one pass; anything out of range gets its precise reason from ``_checked_claims``."""
    return generation <= MAX_ID and all(1 <= o <= MAX_ID and t <= MAX_ID and h <= MAX_HOPS and g <= MAX_ID
                                        for o, t, h, g, _ in claims)


def _checked_claims(generation: Any, claims: Any) -> tuple[int, tuple[Claim, ...]]:
    """The claims section's values in range (the same checks from the wire and from a recording)."""
    check_integer("generation", generation, 0, MAX_ID)
    if not isinstance(claims, (list, tuple)) or len(claims) > MAX_CLAIMS:
        raise ProtocolError("claims", f"not a list of at most {MAX_CLAIMS} claims")
    checked = []
    for claim in claims:
        if not isinstance(claim, (list, tuple)) or len(claim) != 5:
            raise ProtocolError("claims", repr(claim)[:40])
        origin, tick, hops, claim_generation, hold = claim
        checked.append(Claim(check_id(origin), check_integer("tick", tick, 0, MAX_ID),
                             check_integer("hops", hops, 0, MAX_HOPS),
                             check_integer("generation", claim_generation, 0, MAX_ID),
                             check_integer("hold", hold, 0, MAX_HOLD_TICKS)))
    return generation, tuple(checked)


def from_body(cls: type[Message], body: Any) -> Message:
    """A decoded JSON body -> a message of ``cls``, with every check ``decode`` makes on the fields
    (replay rebuilds recorded messages here without encoding them to JSON again)."""
    if cls is Estimate:  # most of what members receive and replay decodes
        if isinstance(body, dict) and "relay" in body:  # a relay's estimate
            body = dict(body)
            if body.pop("relay") is not True:
                raise ProtocolError("relay", "relay is true when present")
            return from_body(Estimate, body).relayed()  # type: ignore[attr-defined]
        if isinstance(body, dict) and "claims" in body:  # rules 8: the claims section, then the fields
            body = dict(body)
            generation, claims = _checked_claims(body.pop("generation", None), body.pop("claims"))
            return from_body(Estimate, body).fenced(generation, claims)  # type: ignore[attr-defined]
        fast = _plain_estimate(body)
        if fast is not None:
            return fast
    return from_fields(cls, body)


def _plain_estimate(body: Any) -> Estimate | None:
    """An ESTIMATE whose every field has exactly its usual JSON type and lies in range, in one pass;
    None for anything else, which the field-by-field checks then take (and, if it is bad, refuse
    with the precise reason). It accepts a subset of what those accept, as the same message."""
    try:
        if len(body) != 11:
            return None
        id_, endpoint, tick, x, low = body["id"], body["endpoint"], body["tick"], body["x"], body["low"]
        low_from, low_tick, low_hops = body["low_from"], body["low_tick"], body["low_hops"]
        ceiling, ceiling_tick, ceiling_hops = body["ceiling"], body["ceiling_tick"], body["ceiling_hops"]
    except (TypeError, KeyError):
        return None
    if type(id_) is int and 1 <= id_ <= MAX_ID and type(endpoint) is str and endpoint.startswith("tcp://") and \
            len(endpoint) <= MAX_ENDPOINT_CHARS and type(x) is float and math.isfinite(x) and \
            (low is None or (type(low) is float and math.isfinite(low))) and \
            type(tick) is int and type(low_tick) is int and type(ceiling_tick) is int and \
            0 <= tick <= MAX_ID and 0 <= low_tick <= MAX_ID and 0 <= ceiling_tick <= MAX_ID and \
            type(low_from) is int and type(ceiling) is int and 0 <= low_from <= MAX_ID and 0 <= ceiling <= MAX_ID and \
            type(low_hops) is int and type(ceiling_hops) is int and 0 <= low_hops <= MAX_HOPS and \
            0 <= ceiling_hops <= MAX_HOPS:
        made = object.__new__(Estimate)  # ``Estimate.of``, from the body: its eleven keys are the fields
        made.__dict__.update(body)
        return made
    return None
