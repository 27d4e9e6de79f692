"""Wire protocol v2: versioned multipart frames with a strict decoder (docs/PROTOCOL.md).

Every message is three ZeroMQ frames:

    [ b"LE/2", TYPE (ASCII), BODY (UTF-8 JSON object) ]

Members of protocol v1 (``LE/1``, whose ESTIMATE had no confirmation fields) are refused with
the reason ``version``; replay of their recordings still decodes v1 (``legacy``).

Decoding is strict: exact frame count, tag and type; size limits; a JSON object
with exactly the expected fields, of the expected types, finite and in range.
Anything else raises ``ProtocolError`` with a short reason that the daemon counts
and logs; a rejected frame never reaches the member state machine.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar

TAG = b"LE/2"
TAG_V1 = b"LE/1"  # recordings made before the ESTIMATE carried its confirmation fields
MAX_HOPS = 4096
MAX_BODY_BYTES = 16 * 1024
MAX_ENDPOINT_CHARS = 256
MAX_ID = 2**53  # IDs are exact integers in JSON doubles up to here
MAX_STEP_DOWN_S = 86400.0
MAX_ADVERT_CHARS = 256


class ProtocolError(ValueError):
    """A frame that is not a valid v1 message; ``reason`` is a short stable key."""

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
    return [TAG, message.type, _ENCODER.encode(message.body()).encode()]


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
    (replay of a recording made under protocol v1 only): also take LE/1 frames, as v1 messages."""
    if len(frames) != 3:
        raise ProtocolError("frame-count", f"{len(frames)} frames, expected 3")
    tag, kind, raw = frames
    if tag != TAG and not (legacy and tag == TAG_V1):
        raise ProtocolError("version", repr(bytes(tag[:16])))
    cls = message_type(bytes(kind), legacy=tag == TAG_V1)
    if cls is None:
        raise ProtocolError("type", repr(bytes(kind[:16])))
    if len(raw) > MAX_BODY_BYTES:
        raise ProtocolError("size", f"{len(raw)} bytes > {MAX_BODY_BYTES}")
    try:
        body = _DECODER.decode(bytes(raw).decode("utf-8"))
    except ProtocolError:
        raise
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise ProtocolError("json", str(error)[:80]) from None
    return from_body(cls, body)


def from_body(cls: type[Message], body: Any) -> Message:
    """A decoded JSON body -> a message of ``cls``, with every check ``decode`` makes on the fields
    (replay rebuilds recorded messages here without encoding them to JSON again)."""
    if cls is Estimate:  # most of what members receive and replay decodes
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
        return Estimate(id_, endpoint, tick, x, low, low_from, low_tick, low_hops, ceiling, ceiling_tick,
                        ceiling_hops)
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
    "low_tick": lambda value: _integer("tick", value, 0, MAX_ID),
    "ceiling_tick": lambda value: _integer("tick", value, 0, MAX_ID),
    "for_s": _for_s,
    "x": lambda value: _number("x", value),
    "low": lambda value: None if value is None else _number("x", value),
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
