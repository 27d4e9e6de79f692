"""Wire protocol v4: versioned frames with a strict decoder (docs/PROTOCOL.md).

ESTIMATE, sent by every member to every neighbour every round, is one binary frame:

    [ b"LE/4" b"E" FIELDS (struct ESTIMATE_FIELDS) ENDPOINT_LENGTH (u16) ENDPOINT (UTF-8) SECTIONS ]

SECTIONS is zero or more (kind u8, length u16, payload): what later features add travels as a
section of its own kind, and a member skips the kinds it does not know, so the frame need not
change version for each (v4's one kind: CLAIMS, the fencing news of docs/SAFETY.md).

Every other message is three ZeroMQ frames:

    [ b"LE/4", TYPE (ASCII), BODY (UTF-8 JSON object) ]

Why the estimate is binary: a member decodes one per neighbour per round, and after a rest
the JSON path ran cold, ten times slower than warm (profiled); one frame also halves the socket
calls per message. Members of protocol v1, v2 or v3 (``LE/1``, ``LE/2``, ``LE/3``) are refused
with the reason ``version``; replay of recordings made with raw frames still decodes them (``legacy``).

Decoding is strict: exact frame count, tag and type; size limits; a JSON object
with exactly the expected fields, of the expected types, finite and in range.
Anything else raises ``ProtocolError`` with a short reason that the daemon counts
and logs; a rejected frame never reaches the member state machine.
"""

from __future__ import annotations

import functools
import json
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple

TAG = b"LE/4"
TAG_V3 = b"LE/3"  # members before claims were fenced (refused on the wire)
TAG_V2 = b"LE/2"  # recordings of raw frames made while ESTIMATE was JSON too
TAG_V1 = b"LE/1"  # recordings made before the ESTIMATE carried its confirmation fields
#: The start of an ESTIMATE's one frame: the tag and the type code.
ESTIMATE_HEAD = TAG + b"E"
#: id, tick, x, low present (0 or 1), low (0.0 when absent), low_from, low_tick, low_hops, ceiling,
#: ceiling_tick, ceiling_hops; little-endian, no padding. The endpoint's UTF-8 fills the rest.
ESTIMATE_FIELDS = struct.Struct("<QQdBdQQHQQH")
ENDPOINT_LENGTH = struct.Struct("<H")
#: A section's head: its kind and the length of its payload.
SECTION_HEAD = struct.Struct("<BH")
#: Section kind 1, CLAIMS: the highest generation heard of (u64), the number of claims (u8), and each
#: claim (``Claim``): origin, its tick, hops, its generation, hold ticks (0: released).
SECTION_CLAIMS = 1
CLAIMS_HEAD = struct.Struct("<QB")
CLAIM_FIELDS = struct.Struct("<QQHQH")
#: The sections of nearly every ESTIMATE of a cluster with a leader: CLAIMS holding one claim, read in one
#: unpack (``decode_estimate``): the leader's claim, relayed by everyone.
ONE_CLAIM = struct.Struct("<BHQBQQHQH")
ONE_CLAIM_HEAD = (1, 9 + 28, 1)  # kind, length, count (the layout of SECTION_HEAD, CLAIMS_HEAD, CLAIM_FIELDS)
#: And of every relay between the rounds in which the leader's claim reaches it: the generation alone.
NO_CLAIM = struct.Struct("<BHQB")
NO_CLAIM_HEAD = (1, 9, 0)
#: At most this many claims in one ESTIMATE: a connected component has one holder, two in a handover.
MAX_CLAIMS = 8
MAX_HOLD_TICKS = 65535
MAX_SECTIONS_BYTES = 1024
MAX_HOPS = 4096
MAX_BODY_BYTES = 16 * 1024
MAX_ENDPOINT_CHARS = 256
MAX_ID = 2**53  # IDs are exact integers in JSON doubles up to here
MAX_STEP_DOWN_S = 86400.0
MAX_ADVERT_CHARS = 256


class ProtocolError(ValueError):
    """Frames that are not a valid message; ``reason`` is a short stable key (docs/PROTOCOL.md)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


@dataclass(frozen=True)
class Message:
    type: ClassVar[bytes] = b""
    peer: ClassVar[bool] = False

    def body(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in field_names(type(self))}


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

    @classmethod
    def of(cls, *values: Any) -> Estimate:
        """An ESTIMATE of values already checked (decoded, or a member's own), all eleven, in field order.
        The same object as ``Estimate(*values)``, made without the frozen dataclass's one setattr call
        per field, which was a third of decoding one: members make one per neighbour per round."""
        made = object.__new__(cls)
        made.__dict__.update(zip(_ESTIMATE_FIELD_NAMES, values, strict=True))
        return made

    def fenced(self, generation: int, claims: tuple[Claim, ...]) -> Estimate:
        """This ESTIMATE carrying the claims section (itself when there is nothing to carry)."""
        if generation or claims:
            self.__dict__["generation"] = generation
            self.__dict__["claims"] = claims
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
class LeaderRequest(Message):
    type: ClassVar[bytes] = b"LEADER?"


@dataclass(frozen=True)
class StatusRequest(Message):
    type: ClassVar[bytes] = b"STATUS?"


@dataclass(frozen=True)
class SetIdRequest(Message):
    id: int
    type: ClassVar[bytes] = b"SET-ID"


@dataclass(frozen=True)
class StepDownRequest(Message):
    """Give up leadership for ``for_s`` seconds without leaving (docs/OPERATIONS.md, "Step down")."""

    for_s: float
    type: ClassVar[bytes] = b"STEP-DOWN"


@dataclass(frozen=True)
class WatchRequest(Message):
    """Subscribe (or renew) this DEALER identity to leader changes for ``WATCH_LEASE_S``."""

    type: ClassVar[bytes] = b"WATCH"


@dataclass(frozen=True)
class Reply(Message):
    """A reply or pushed event: ``kind`` says which, ``data`` carries the fields."""

    kind: str
    data: dict[str, Any]
    type: ClassVar[bytes] = b"REPLY"


@functools.cache
def field_names(cls: type[Message]) -> tuple[str, ...]:
    """The body fields of a message class (cached: this is on every message's path)."""
    return tuple(f.name for f in fields(cls))


_ESTIMATE_FIELD_NAMES = field_names(Estimate)

MESSAGE_TYPES: dict[bytes, type[Message]] = {
    cls.type: cls for cls in (Hello, Estimate, Advert, Bye, LeaderRequest, StatusRequest, SetIdRequest, StepDownRequest,
                              WatchRequest, Reply)
}


def message_type(kind: bytes, legacy: bool = False) -> type[Message] | None:
    """The class of a message type; ``legacy``: as protocol v1 had it (replay of old recordings)."""
    if legacy and kind == EstimateV1.type:
        return EstimateV1
    return MESSAGE_TYPES.get(kind)


#: Built once: ``json.dumps`` and ``json.loads`` with options build a new encoder or decoder on every
#: call, which was a tenth of a member's decoding on its hottest path.
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def encode(message: Message) -> list[bytes]:
    if type(message) is Estimate:
        return [encode_estimate(message)]
    return [TAG, message.type, json_body(message)]


def encode_estimate(message: Estimate) -> bytes:
    """An ESTIMATE's one frame (docs/PROTOCOL.md, "ESTIMATE")."""
    low = message.low
    endpoint = message.endpoint.encode()
    frame = ESTIMATE_HEAD + ESTIMATE_FIELDS.pack(
        message.id, message.tick, message.x, low is not None, 0.0 if low is None else low, message.low_from,
        message.low_tick, message.low_hops, message.ceiling, message.ceiling_tick, message.ceiling_hops) + \
        ENDPOINT_LENGTH.pack(len(endpoint)) + endpoint
    claims = message.claims
    if len(claims) == 1:
        frame += ONE_CLAIM.pack(*ONE_CLAIM_HEAD[:2], message.generation, 1, *claims[0])
    elif not claims and message.generation:
        frame += NO_CLAIM.pack(*NO_CLAIM_HEAD[:2], message.generation, 0)
    elif message.generation or claims:
        payload = CLAIMS_HEAD.pack(message.generation, len(claims)) + \
            b"".join([CLAIM_FIELDS.pack(*claim) for claim in claims])
        frame += SECTION_HEAD.pack(SECTION_CLAIMS, len(payload)) + payload
    return frame


#: An ESTIMATE's fields as ``_ENCODER`` writes them (the same bytes: tested), without building a dict:
#: a member records every estimate it receives this way (docs/RECORDING.md).
_ESTIMATE_JSON = ('{"id":%d,"endpoint":%s,"tick":%d,"x":%s,"low":%s,"low_from":%d,"low_tick":%d,"low_hops":%d,'
                  '"ceiling":%d,"ceiling_tick":%d,"ceiling_hops":%d}')
_json_string = json.encoder.encode_basestring_ascii  # what _ENCODER writes a string with (ensure_ascii)


def json_body(message: Message) -> bytes:
    """A message's fields as one compact JSON object: the body frame of every message but ESTIMATE, and
    how the recording keeps every received message."""
    if type(message) is Estimate:
        m: Estimate = message  # type: ignore[assignment]
        low = "null" if m.low is None else float.__repr__(m.low)
        text = _ESTIMATE_JSON % (m.id, _json_string(m.endpoint), m.tick, float.__repr__(m.x), low, m.low_from,
                                 m.low_tick, m.low_hops, m.ceiling, m.ceiling_tick, m.ceiling_hops)
        if m.generation or m.claims:  # the claims section, only when there is one (``Estimate.fenced``)
            claims = ",".join(["[%d,%d,%d,%d,%d]" % claim for claim in m.claims])  # noqa: UP031 - the faster
            text = '%s,"generation":%d,"claims":[%s]}' % (text[:-1], m.generation, claims)  # noqa: UP031
        return text.encode()
    return _ENCODER.encode(message.body()).encode()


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


def _reject_constant(token: str) -> float:
    raise ProtocolError("non-finite", token)


_DECODER = json.JSONDecoder(parse_constant=_reject_constant)


def decode(frames: list[bytes], legacy: bool = False) -> Message:
    """Frames -> Message, or ProtocolError. Never trusts anything from the network. ``legacy``
    (replay of a recording of raw frames made under protocol v1 or v2): also take LE/1 frames, as
    v1 messages, and LE/2 frames, whose ESTIMATE was three frames of JSON."""
    if len(frames) == 1:
        return decode_estimate(frames[0])
    if len(frames) != 3:
        raise ProtocolError("frame-count", f"{len(frames)} frames, expected 1 (ESTIMATE) or 3")
    tag, kind, raw = frames
    if tag != TAG and not (legacy and tag in (TAG_V1, TAG_V2)):
        raise ProtocolError("version", repr(bytes(tag[:16])))
    cls = message_type(bytes(kind), legacy=tag == TAG_V1)
    if cls is None:
        raise ProtocolError("type", repr(bytes(kind[:16])))
    if cls is Estimate and tag == TAG:
        raise ProtocolError("frame-count", "an ESTIMATE of protocol v3 is one binary frame")
    if len(raw) > MAX_BODY_BYTES:
        raise ProtocolError("size", f"{len(raw)} bytes > {MAX_BODY_BYTES}")
    try:
        body = _DECODER.decode(bytes(raw).decode("utf-8"))
    except ProtocolError:
        raise
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise ProtocolError("json", str(error)[:80]) from None
    return from_body(cls, body)


_LENGTH_AT = len(ESTIMATE_HEAD) + ESTIMATE_FIELDS.size
_ENDPOINT_AT = _LENGTH_AT + ENDPOINT_LENGTH.size
#: UTF-8: at most 4 bytes a character; then the sections.
_MAX_ESTIMATE_BYTES = _ENDPOINT_AT + 4 * MAX_ENDPOINT_CHARS + MAX_SECTIONS_BYTES
_NO_LOW = bytes(8)
_LOW_AT = len(ESTIMATE_HEAD) + struct.calcsize("<QQdB")


def decode_estimate(frame: bytes) -> Estimate:
    """An ESTIMATE's one frame -> Estimate, or ProtocolError: the same checks as every other message
    (``_from_fields`` gives the reason of a refusal), and ``low`` absent only as 0 and eight zero bytes."""
    frame = bytes(frame)
    if not frame.startswith(ESTIMATE_HEAD):
        if frame[:3] == b"LE/" and frame[:4] != TAG:
            raise ProtocolError("version", repr(frame[:16]))
        raise ProtocolError("frame-count", f"1 frame that is not an ESTIMATE: {frame[:16]!r}")
    if not _ENDPOINT_AT <= len(frame) <= _MAX_ESTIMATE_BYTES:
        raise ProtocolError("size", f"an ESTIMATE of {len(frame)} bytes, expected {_ENDPOINT_AT} to "
                                    f"{_MAX_ESTIMATE_BYTES}")
    id_, tick, x, has_low, low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops = \
        ESTIMATE_FIELDS.unpack_from(frame, len(ESTIMATE_HEAD))
    (length,) = ENDPOINT_LENGTH.unpack_from(frame, _LENGTH_AT)
    sections_at = _ENDPOINT_AT + length
    if sections_at > len(frame) or length > 4 * MAX_ENDPOINT_CHARS:
        raise ProtocolError("size", f"an endpoint of {length} bytes in an ESTIMATE of {len(frame)}")
    try:
        endpoint = frame[_ENDPOINT_AT:sections_at].decode("utf-8")
    except UnicodeDecodeError as error:
        raise ProtocolError("endpoint", str(error)[:80]) from None
    if sections_at == len(frame):
        generation, claims = 0, ()
    elif len(frame) - sections_at == NO_CLAIM.size:
        kind, length, generation, count = NO_CLAIM.unpack_from(frame, sections_at)
        if (kind, length, count) != NO_CLAIM_HEAD or generation > MAX_ID:
            generation, claims = _sections(frame, sections_at)
        else:
            claims = ()
    elif len(frame) - sections_at == ONE_CLAIM.size:  # the usual: one claim (checked below with the rest)
        kind, length, generation, count, origin, claim_tick, hops, claim_generation, hold = \
            ONE_CLAIM.unpack_from(frame, sections_at)
        # ``_claims_in_range`` written out for one claim: its generator cost 5 us here, on every estimate.
        if (kind, length, count) != ONE_CLAIM_HEAD or not 1 <= origin <= MAX_ID or claim_tick > MAX_ID or \
                hops > MAX_HOPS or claim_generation > MAX_ID or generation > MAX_ID:
            generation, claims = _sections(frame, sections_at)
        else:
            claims = ((origin, claim_tick, hops, claim_generation, hold),)
    else:
        generation, claims = _sections(frame, sections_at)
    if has_low == 0 and frame[_LOW_AT:_LOW_AT + 8] == _NO_LOW:
        low = None
    elif has_low != 1:
        raise ProtocolError("low", f"low present is {has_low}, expected 0 (with low 0.0) or 1")
    # Unsigned fields: only the upper bounds are left to check.
    if 1 <= id_ <= MAX_ID and tick <= MAX_ID and low_tick <= MAX_ID and ceiling_tick <= MAX_ID and \
            low_from <= MAX_ID and ceiling <= MAX_ID and low_hops <= MAX_HOPS and ceiling_hops <= MAX_HOPS and \
            math.isfinite(x) and (low is None or math.isfinite(low)) and endpoint.startswith("tcp://") and \
            len(endpoint) <= MAX_ENDPOINT_CHARS:
        return Estimate.of(id_, endpoint, tick, x, low, low_from, low_tick, low_hops, ceiling, ceiling_tick,
                           ceiling_hops).fenced(generation, claims)
    body = {"id": id_, "endpoint": endpoint, "tick": tick, "x": x, "low": low, "low_from": low_from,
            "low_tick": low_tick, "low_hops": low_hops, "ceiling": ceiling, "ceiling_tick": ceiling_tick,
            "ceiling_hops": ceiling_hops}
    return _from_fields(Estimate, body)  # type: ignore[return-value]  # raises: the precise reason


def _sections(frame: bytes, at: int) -> tuple[int, tuple[Claim, ...]]:
    """The sections after an ESTIMATE's endpoint: (generation, claims) from CLAIMS, other kinds skipped
    (a later protocol's, which this member does not read); ProtocolError if they do not fill the frame."""
    generation, claims = 0, ()
    while at < len(frame):
        if at + SECTION_HEAD.size > len(frame):
            raise ProtocolError("section", f"{len(frame) - at} bytes left, less than a section's head")
        kind, length = SECTION_HEAD.unpack_from(frame, at)
        at += SECTION_HEAD.size
        if at + length > len(frame):
            raise ProtocolError("section", f"section {kind} of {length} bytes, {len(frame) - at} left")
        if kind == SECTION_CLAIMS:
            generation, claims = _claims_section(frame[at:at + length])
        at += length
    return generation, claims


def _claims_section(payload: bytes) -> tuple[int, tuple[Claim, ...]]:
    if len(payload) < CLAIMS_HEAD.size:
        raise ProtocolError("claims", f"a CLAIMS section of {len(payload)} bytes")
    generation, count = CLAIMS_HEAD.unpack_from(payload)
    if count > MAX_CLAIMS or len(payload) != CLAIMS_HEAD.size + count * CLAIM_FIELDS.size:
        raise ProtocolError("claims", f"{count} claims in {len(payload)} bytes (at most {MAX_CLAIMS})")
    claims = tuple(CLAIM_FIELDS.iter_unpack(payload[CLAIMS_HEAD.size:]))  # plain tuples: a Claim's fields
    return (generation, claims) if _claims_in_range(generation, claims) else _checked_claims(generation, claims)


def _claims_in_range(generation: int, claims: tuple[tuple[int, ...], ...]) -> bool:
    """Unsigned fields of the wire, hold in its 16 bits: only the upper bounds (and an origin of 0) are left
    to check, in one pass; anything out of range gets its precise reason from ``_checked_claims``."""
    return generation <= MAX_ID and all(1 <= o <= MAX_ID and t <= MAX_ID and h <= MAX_HOPS and g <= MAX_ID
                                        for o, t, h, g, _ in claims)


def _checked_claims(generation: Any, claims: Any) -> tuple[int, tuple[Claim, ...]]:
    """The claims section's values in range (the same checks from the wire and from a recording)."""
    _integer("generation", generation, 0, MAX_ID)
    if not isinstance(claims, (list, tuple)) or len(claims) > MAX_CLAIMS:
        raise ProtocolError("claims", f"not a list of at most {MAX_CLAIMS} claims")
    checked = []
    for claim in claims:
        if not isinstance(claim, (list, tuple)) or len(claim) != 5:
            raise ProtocolError("claims", repr(claim)[:40])
        origin, tick, hops, claim_generation, hold = claim
        checked.append(Claim(_id(origin), _integer("tick", tick, 0, MAX_ID), _integer("hops", hops, 0, MAX_HOPS),
                             _integer("generation", claim_generation, 0, MAX_ID),
                             _integer("hold", hold, 0, MAX_HOLD_TICKS)))
    return generation, tuple(checked)


def from_body(cls: type[Message], body: Any) -> Message:
    """A decoded JSON body -> a message of ``cls``, with every check ``decode`` makes on the fields
    (replay rebuilds recorded messages here without encoding them to JSON again)."""
    if cls is Estimate:  # most of what members receive and replay decodes
        if isinstance(body, dict) and "claims" in body:  # rules 8: the claims section, then the fields
            body = dict(body)
            generation, claims = _checked_claims(body.pop("generation", None), body.pop("claims"))
            return from_body(Estimate, body).fenced(generation, claims)  # type: ignore[attr-defined]
        fast = _plain_estimate(body)
        if fast is not None:
            return fast
    return _from_fields(cls, body)


def _from_fields(cls: type[Message], body: Any) -> Message:
    """``from_body`` field by field: the reference the fast path for ESTIMATE is tested against."""
    if not isinstance(body, dict):
        raise ProtocolError("json", "body is not an object")
    expected = field_names(cls)
    if len(body) != len(expected) or not all(name in body for name in expected):
        raise ProtocolError("fields", f"got {sorted(body)[:8]}, expected {sorted(expected)}")
    values = {name: _field(name, body[name]) for name in expected}
    if cls is Reply and _depth(values["data"]) > 8:
        raise ProtocolError("json", "reply data nested too deep")
    return cls(**values)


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


def check_advert(value: Any) -> str:
    """An advertised value: a string of at most MAX_ADVERT_CHARS printable characters."""
    if not isinstance(value, str) or len(value) > MAX_ADVERT_CHARS or not value.isprintable():
        raise ProtocolError("value", f"{value!r}"[:60] + f" is not a printable string of at most {MAX_ADVERT_CHARS}")
    return value


def _integer(name: str, value: Any, low: int, high: int, what: str | None = None) -> int:
    # type() rather than isinstance(): a JSON bool is not an integer here
    if type(value) is not int or not low <= value <= high:
        raise ProtocolError(name, f"{value!r} {what}" if what else repr(value)[:40])
    return value


def _number(name: str, value: Any) -> float:
    if type(value) is float and math.isfinite(value):
        return value
    if type(value) is int:
        try:
            return float(value)
        except OverflowError:  # an integer of hundreds of digits: too large for any estimate
            pass
    raise ProtocolError(name, repr(value)[:40])


def _endpoint(value: Any) -> str:
    if not isinstance(value, str) or not value.startswith("tcp://") or len(value) > MAX_ENDPOINT_CHARS:
        raise ProtocolError("endpoint", repr(value)[:60])
    return value


def _for_s(value: Any) -> float:
    if type(value) not in (int, float) or not 0 < value <= MAX_STEP_DOWN_S:
        raise ProtocolError("for_s", f"{value!r}"[:40] + f" is not a number of seconds in (0, {MAX_STEP_DOWN_S}]")
    return float(value)


def _flag(value: Any) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError("reply", repr(value)[:40])
    return value


def _kind(value: Any) -> str:
    if not isinstance(value, str) or len(value) > 64:
        raise ProtocolError("kind", repr(value)[:40])
    return value


def _data(value: Any) -> dict:
    if not isinstance(value, dict):
        raise ProtocolError("data", "not an object")
    return value


def _id(value: Any) -> int:
    return _integer("id", value, 1, MAX_ID, "is not an integer in [1, 2^53]")


#: The check of every field of every message, by name (one lookup a field: a member decodes each
#: message it receives, and replay every message recorded).
_FIELDS: dict[str, Callable[[Any], Any]] = {
    "value": check_advert,
    "id": _id,
    "origin": _id,
    "tick": lambda value: _integer("tick", value, 0, MAX_ID),
    "low_tick": lambda value: _integer("low_tick", value, 0, MAX_ID),
    "ceiling_tick": lambda value: _integer("ceiling_tick", value, 0, MAX_ID),
    "for_s": _for_s,
    "x": lambda value: _number("x", value),
    "low": lambda value: None if value is None else _number("low", value),
    "endpoint": _endpoint,
    "low_hops": lambda value: _integer("low_hops", value, 0, MAX_HOPS),
    "ceiling_hops": lambda value: _integer("ceiling_hops", value, 0, MAX_HOPS),
    "ceiling": lambda value: _integer("ceiling", value, 0, MAX_ID, "is not 0 or an ID"),
    "low_from": lambda value: _integer("low_from", value, 0, MAX_ID, "is not 0 or an ID"),
    "reply": _flag,
    "kind": _kind,
    "data": _data,
}


def _field(name: str, value: Any) -> Any:
    check = _FIELDS.get(name)
    if check is None:  # pragma: no cover - every field is listed above
        raise ProtocolError("fields", name)
    return check(value)


def _depth(value: Any, level: int = 0) -> int:
    if isinstance(value, dict):
        return max((_depth(v, level + 1) for v in value.values()), default=level + 1)
    if isinstance(value, list):
        return max((_depth(v, level + 1) for v in value), default=level + 1)
    return level
