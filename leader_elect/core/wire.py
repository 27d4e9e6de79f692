"""What every message of wire protocol v5 shares, and the control messages: light enough for a command.

The tag, the limits, ``ProtocolError``, the ``Message`` base, the JSON framing of every message but the
binary ESTIMATES (``[ b"LE/5", TYPE, BODY ]``), the check of every field, and the control requests and
``Reply``. A control command run as a process needs only these: the peer messages and the ESTIMATES
codec (core/protocol.py) are dataclasses, and creating those classes and importing ``dataclasses``
was a third of a command's start (``python -X importtime``), so the control messages here are plain
classes with the same behaviour: frozen, compared, hashed and shown by their fields (``Control``).
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Callable

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from typing import Any, ClassVar


TAG = b"LE/5"
TAG_V4 = b"LE/4"  # members of one election each (refused on the wire)
TAG_V3 = b"LE/3"  # members before claims were fenced (refused on the wire)
TAG_V2 = b"LE/2"  # recordings of raw frames made while ESTIMATE was JSON too
TAG_V1 = b"LE/1"  # recordings made before the ESTIMATE carried its confirmation fields
#: At most this many elections in one daemon, and so in one ESTIMATES frame, HELLO or BYE.
MAX_ELECTIONS = 128
MAX_ELECTION_CHARS = 64
#: The election of a member given only ``--id``, and of a request that names none.
DEFAULT_ELECTION = "default"
_ELECTION_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
MAX_HOPS = 4096
MAX_BODY_BYTES = 16 * 1024
#: A REPLY's body may be larger: a client reads it from the member it asked, and ``status`` of a member of many
#: elections with many neighbours each is tens of KiB (18,690 bytes for 10 elections at 7 neighbours).
MAX_REPLY_BODY_BYTES = 1024 * 1024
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


class Message:
    """A message of the protocol: its ``type`` (the TYPE frame), whether it is a ``peer`` message, and its
    fields (``body``)."""

    type: ClassVar[bytes] = b""
    peer: ClassVar[bool] = False
    #: Fields a body may leave out (they take their defaults): ``election`` of a control request.
    optional: ClassVar[tuple[str, ...]] = ()

    def body(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in field_names(type(self))}


class Control(Message):
    """A control request or reply: its ``fields`` in order (``defaults`` for those that may be left out),
    frozen, equal when of one class with equal fields, hashed and shown by them, as a frozen dataclass."""

    fields: ClassVar[tuple[str, ...]] = ()
    defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        name = type(self).__name__
        if len(args) > len(self.fields):
            raise TypeError(f"{name}() takes {len(self.fields)} arguments, got {len(args)}")
        values = dict(zip(self.fields, args, strict=False))  # fewer args than fields: the rest by name
        for key, value in kwargs.items():
            if key not in self.fields or key in values:
                raise TypeError(f"{name}() got an unexpected or repeated argument {key!r}")
            values[key] = value
        for key in self.fields:
            if key not in values:
                if key not in self.defaults:
                    raise TypeError(f"{name}() missing argument {key!r}")
                values[key] = self.defaults[key]
        self.__dict__.update({key: values[key] for key in self.fields})

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"cannot assign to field {name!r} of a {type(self).__name__}")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"cannot delete field {name!r} of a {type(self).__name__}")

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self.__dict__ == other.__dict__

    def __hash__(self) -> int:
        return hash(tuple(self.__dict__.values()))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{key}={value!r}' for key, value in self.__dict__.items())})"


# --- control requests and replies ----------------------------------------------

class LeaderRequest(Control):
    election: str
    fields = ("election",)
    defaults = {"election": DEFAULT_ELECTION}
    type = b"LEADER?"
    optional = ("election",)


class StatusRequest(Control):
    type = b"STATUS?"


class SetIdRequest(Control):
    id: int
    election: str
    fields = ("id", "election")
    defaults = {"election": DEFAULT_ELECTION}
    type = b"SET-ID"
    optional = ("election",)


class StepDownRequest(Control):
    """Give up leadership for ``for_s`` seconds without leaving (docs/OPERATIONS.md, "Step down")."""

    for_s: float
    election: str
    fields = ("for_s", "election")
    defaults = {"election": DEFAULT_ELECTION}
    type = b"STEP-DOWN"
    optional = ("election",)


class WatchRequest(Control):
    """Subscribe (or renew) this DEALER identity to leader changes of ``election`` for ``WATCH_LEASE_S``."""

    election: str
    fields = ("election",)
    defaults = {"election": DEFAULT_ELECTION}
    type = b"WATCH"
    optional = ("election",)


class JoinElectionRequest(Control):
    """Take part in ``election`` from now on: with ID ``id``, or as a relay (``relay``: ``id`` names it only)."""

    election: str
    id: int
    relay: bool
    fields = ("election", "id", "relay")
    type = b"JOIN-ELECTION"


class LeaveElectionRequest(Control):
    """Leave ``election`` (its claim released, BYE in it to every neighbour) and keep the others."""

    election: str
    fields = ("election",)
    type = b"LEAVE-ELECTION"


class Reply(Control):
    """A reply or pushed event: ``kind`` says which, ``data`` carries the fields."""

    kind: str
    data: dict[str, Any]
    fields = ("kind", "data")
    type = b"REPLY"


CONTROL_TYPES: dict[bytes, type[Control]] = {cls.type: cls for cls in (
    LeaderRequest, StatusRequest, SetIdRequest, StepDownRequest, WatchRequest, JoinElectionRequest,
    LeaveElectionRequest, Reply)}


@functools.cache
def field_names(cls: type[Message]) -> tuple[str, ...]:
    """The body fields of a message class (cached: this is on every message's path); a peer message's are
    its dataclass fields (core/protocol.py, which has loaded ``dataclasses``)."""
    if issubclass(cls, Control):
        return cls.fields
    from dataclasses import fields

    return tuple(f.name for f in fields(cls))


#: Built once: ``json.dumps`` and ``json.loads`` with options build a new encoder or decoder on every
#: call, which was a tenth of a member's decoding on its hottest path.
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def _reject_constant(token: str) -> float:
    raise ProtocolError("non-finite", token)


_DECODER = json.JSONDecoder(parse_constant=_reject_constant)


def body_json(message: Message) -> bytes:
    """A message's fields as one compact JSON object (floats as repr writes them, no NaN)."""
    return _ENCODER.encode(message.body()).encode()


def json_frames(message: Message) -> list[bytes]:
    """The three frames of a message with a JSON body (every one but ESTIMATES)."""
    return [TAG, message.type, body_json(message)]


def json_body_of(raw: bytes, limit: int = MAX_BODY_BYTES) -> Any:
    """A BODY frame -> its JSON value, or ProtocolError (``size`` over ``limit`` bytes, ``json``; NaN and
    infinities refused)."""
    if len(raw) > limit:
        raise ProtocolError("size", f"{len(raw)} bytes > {limit}")
    try:
        return _DECODER.decode(bytes(raw).decode("utf-8"))
    except ProtocolError:
        raise
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise ProtocolError("json", str(error)[:80]) from None


def decode_reply(frames: list[bytes]) -> Reply:
    """A member's reply (what a control client waits for), with the checks ``protocol.decode`` makes;
    ProtocolError for anything else, a peer message too."""
    if len(frames) != 3:
        raise ProtocolError("frame-count", f"{len(frames)} frames, expected 3")
    tag, kind, raw = frames
    if tag != TAG:
        raise ProtocolError("version", repr(bytes(tag[:16])))
    if bytes(kind) != Reply.type:
        raise ProtocolError("type", repr(bytes(kind[:16])))
    return from_fields(Reply, json_body_of(raw, MAX_REPLY_BODY_BYTES))  # type: ignore[return-value]


def check_election(value: Any) -> str:
    """An election's name: 1 to 64 letters, digits, '_', '.' or '-', starting with a letter or digit."""
    if not isinstance(value, str) or not _ELECTION_NAME.fullmatch(value):
        raise ProtocolError("election", f"{value!r}"[:70] + " is not an election name (1 to 64 letters, digits, "
                                        "'_', '.', '-', starting with a letter or digit)")
    return value


def _elections(value: Any) -> dict[str, int]:
    if not isinstance(value, dict) or not 1 <= len(value) <= MAX_ELECTIONS:
        raise ProtocolError("elections", f"not an object of 1 to {MAX_ELECTIONS} elections")
    for name, id_ in value.items():
        check_election(name)
        check_id(id_)
    return value


def from_fields(cls: type[Message], body: Any) -> Message:
    """A decoded JSON body -> a message of ``cls``, field by field (``protocol.from_body`` takes the
    estimates' fast path first, and is tested against this)."""
    if not isinstance(body, dict):
        raise ProtocolError("json", "body is not an object")
    expected = field_names(cls)
    optional = cls.optional
    if not all(name in body for name in expected if name not in optional) or \
            not all(name in expected for name in body):
        raise ProtocolError("fields", f"got {sorted(body)[:8]}, expected {sorted(expected)}")
    values = {name: _field(name, body[name]) for name in expected if name in body}
    if cls is Reply and _depth(values["data"]) > 8:
        raise ProtocolError("json", "reply data nested too deep")
    return cls(**values)


def check_advert(value: Any) -> str:
    """An advertised value: a string of at most MAX_ADVERT_CHARS printable characters."""
    if not isinstance(value, str) or len(value) > MAX_ADVERT_CHARS or not value.isprintable():
        raise ProtocolError("value", f"{value!r}"[:60] + f" is not a printable string of at most {MAX_ADVERT_CHARS}")
    return value


def check_integer(name: str, value: Any, low: int, high: int, what: str | None = None) -> int:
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


def check_endpoint(value: Any) -> str:
    if not isinstance(value, str) or not value.startswith("tcp://") or len(value) > MAX_ENDPOINT_CHARS:
        raise ProtocolError("endpoint", repr(value)[:60])
    return value


def _for_s(value: Any) -> float:
    if type(value) not in (int, float) or not 0 < value <= MAX_STEP_DOWN_S:
        raise ProtocolError("for_s", f"{value!r}"[:40] + f" is not a number of seconds in (0, {MAX_STEP_DOWN_S}]")
    return float(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError(name, repr(value)[:40])
    return value


def _kind(value: Any) -> str:
    if not isinstance(value, str) or len(value) > 64:
        raise ProtocolError("kind", repr(value)[:40])
    return value


def _data(value: Any) -> dict:
    if not isinstance(value, dict):
        raise ProtocolError("data", "not an object")
    return value


def check_id(value: Any) -> int:
    return check_integer("id", value, 1, MAX_ID, "is not an integer in [1, 2^53]")


#: The check of every field of every message, by name (one lookup a field: a member decodes each
#: message it receives, and replay every message recorded).
_FIELDS: dict[str, Callable[[Any], Any]] = {
    "value": check_advert,
    "id": check_id,
    "origin": check_id,
    "tick": lambda value: check_integer("tick", value, 0, MAX_ID),
    "low_tick": lambda value: check_integer("low_tick", value, 0, MAX_ID),
    "ceiling_tick": lambda value: check_integer("ceiling_tick", value, 0, MAX_ID),
    "for_s": _for_s,
    "x": lambda value: _number("x", value),
    "low": lambda value: None if value is None else _number("low", value),
    "endpoint": check_endpoint,
    "low_hops": lambda value: check_integer("low_hops", value, 0, MAX_HOPS),
    "ceiling_hops": lambda value: check_integer("ceiling_hops", value, 0, MAX_HOPS),
    "ceiling": lambda value: check_integer("ceiling", value, 0, MAX_ID, "is not 0 or an ID"),
    "low_from": lambda value: check_integer("low_from", value, 0, MAX_ID, "is not 0 or an ID"),
    "reply": lambda value: _flag("reply", value),
    "relay": lambda value: _flag("relay", value),
    "election": check_election,
    "elections": _elections,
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
