"""Every record the recording holds, defined once: its channel's JSON schema, how it is written from
the member's outputs, and how it is read back, side by side (docs/RECORDING.md has the channels).

The sink (record/sink.py) writes with these, replay (record/replay.py) and analysis read with them;
nobody else spells a record's keys.
"""

from __future__ import annotations

import json
from typing import Any

import msgspec

from ..core.inputs import INPUT_KINDS, Tick
from ..core.outputs import MemberEvent, Readout, TickRecord
from ..core.protocol import Claim, Message

#: The law's fields of a /tick record, in TickRecord's order (``tick_record``, ``recorded_tick``).
TICK_FIELDS: tuple[str, ...] = TickRecord._fields

_NUMBER = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_OBJ = {"type": "object"}

#: One input to the state machine. Recordings before batching (RECORDING.md) held one of these per
#: /input record, with its own ``seq`` and, for a receive, the raw frames in ``frames_b64`` too.
_INPUT = {"type": "object",
          "properties": {"kind": {"enum": list(INPUT_KINDS)},
                         "type": _STR, "message": _OBJ, "sender_b64": _STR, "endpoint": _STR, "new_id": _INT,
                         "elapsed": _INT, "missed_ticks": _INT},
          "required": ["kind"]}

_LAW_SCHEMA = {name: _INT if name == "tick" else {"type": "array", "items": {"type": "array"}}
               if name == "neighbours" else _NUMBER for name in TICK_FIELDS}

SCHEMAS: dict[str, dict[str, Any]] = {
    "/config": {"title": "leader_elect.Config", "type": "object",
                "properties": {"member": _STR, "run_id": _STR, "file_seq": _INT, "config": _OBJ,
                               "seeds": {"type": "array", "items": _STR}, "tick_ms": _NUMBER, "bind": _STR},
                "required": ["member", "config", "seeds"]},
    "/input": {"title": "leader_elect.Inputs", "type": "object",
               "properties": {"seq": _INT, "inputs": {"type": "array", "items": _INPUT}},
               "required": ["seq", "inputs"]},
    "/tick": {"title": "leader_elect.Tick", "type": "object",
              "properties": {"input_seq": _INT, **_LAW_SCHEMA, "leader": {"type": ["integer", "null"]}, "state": _STR,
                             "claim": {"type": "boolean"}},
              "required": list(TICK_FIELDS)},
    "/sent": {"title": "leader_elect.Sent", "type": "object",
              "properties": {"input_seq": _INT, "to": {"type": "array", "items": _STR}, "type": _STR, "body": _OBJ},
              "required": ["input_seq", "to", "type", "body"]},
    "/events": {"title": "leader_elect.Event", "type": "object",
                "properties": {"input_seq": _INT, "kind": _STR, "data": _OBJ}, "required": ["kind", "data"]},
    "/control": {"title": "leader_elect.Control", "type": "object",
                 "properties": {"request_type": _STR, "request": _OBJ, "reply_kind": _STR, "reply": _OBJ},
                 "required": ["request_type", "reply_kind"]},
    "/rejects": {"title": "leader_elect.Reject", "type": "object",
                 "properties": {"reason": _STR, "detail": _STR, "frames_b64": {"type": "array", "items": _STR}},
                 "required": ["reason"]},
}
CHANNELS = tuple(SCHEMAS)


#: Built once (``json.dumps`` with options builds an encoder per call, on every record).
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)
_string = json.encoder.encode_basestring_ascii  # how it writes a string


def encode_record(record: dict[str, Any]) -> bytes:
    """A record as the channels hold it: compact JSON, no NaN (floats round-trip exactly)."""
    return _ENCODER.encode(record).encode()


#: The records of every round of every election (/tick, /sent, each received message) are encoded by msgspec,
#: in C: an ESTIMATE's fields in 0.65 µs against 3.5 µs for their text built in Python, a /tick in 1.3 against
#: 4.7, which took 15% off what each election adds to a resting round in memory (docs/OPERATIONS.md,
#: "Elections"). The same JSON values, floats bit for bit (both write the shortest text that reads back as the
#: same double; msgspec writes 1e16 where ``json`` writes 1e+16) and non-ASCII as UTF-8 (tested). Their numbers
#: are finite by construction (the law's, and fields ``protocol.decode`` checked), which is what
#: ``encode_record``'s refusal of NaN guards for the rest.
_ROUND_ENCODER = msgspec.json.Encoder()
encode_round_record = _ROUND_ENCODER.encode


# --- /input ---------------------------------------------------------------------------------

_TICK_INPUT = b'{"kind":%s,"elapsed":%%d}' % _string(Tick.kind).encode()


def encoded_input(kind: str, details: dict[str, Any] | None) -> bytes:
    """An input other than a received message as an /input record holds it: ``{"kind": kind, **details}``
    as the writer encodes it, the same bytes (tested); a tick's (every round of every election) written
    by hand."""
    if details is None:
        return b'{"kind":%s}' % _string(kind).encode()
    if kind == Tick.kind and len(details) == 1 and type(elapsed := details.get("elapsed")) is int:
        return _TICK_INPUT % elapsed
    return encode_record({"kind": kind, **details})


# --- /tick ---------------------------------------------------------------------------------

def tick_record(seq: int, tick: TickRecord, readout: Readout) -> dict[str, Any]:
    """A tick that ran the law, and the readout after it (``claim`` only while claiming: rules 8)."""
    record = {"input_seq": seq, "tick": tick.tick, "x_before": tick.x_before, "x_after": tick.x_after, "M": tick.M,
              "mu": tick.mu, "k": tick.k, "h": tick.h, "neighbours": tick.neighbours,  # pairs: JSON arrays
              "leader": readout.leader, "state": readout.state}
    if readout.is_leader:  # the claim (rules 8: a stable leader may still wait for an old one's)
        record["claim"] = True
    return record


def encoded_tick(seq: int, tick: TickRecord, readout: Readout) -> bytes:
    """``tick_record`` as the channel holds it (``encode_round_record``): a member writes one every round of every
    election."""
    return encode_round_record(tick_record(seq, tick, readout))


def recorded_tick(record: dict[str, Any]) -> TickRecord:
    """The law's fields of a /tick record, as the member computed them (floats bit for bit: JSON keeps them)."""
    return TickRecord(record["tick"], record["x_before"], record["x_after"], record["M"], record["mu"], record["k"],
                      record["h"], tuple(map(tuple, record["neighbours"])))


def recorded_readout(record: dict[str, Any]) -> tuple[int | None, str] | None:
    """(leader, state) of a /tick record; None in recordings from before the readout was recorded (v1)."""
    return (record["leader"], record["state"]) if "state" in record else None


def recorded_claim(record: dict[str, Any], rules: int) -> bool:
    """Was the member claiming after this tick? Rules 8 record it; before, the stable leader claimed."""
    if rules >= 8:
        return record.get("claim", False)
    return record.get("state") == "stable" and record.get("leader") == record["M"]


# --- /sent ---------------------------------------------------------------------------------

def sent_records(seq: int, sends: list[tuple[str, Message]]) -> list[dict[str, Any]]:
    """One /sent record per message, with every recipient: a tick's ESTIMATE goes to all
    neighbours, and recording it once per neighbour would multiply the cost of recording."""
    groups: list[dict[str, Any]] = []
    previous = None
    for endpoint, message in sends:
        if groups and (message is previous or message == previous):  # a tick sends one object to all
            groups[-1]["to"].append(endpoint)
        else:
            groups.append({"input_seq": seq, "to": [endpoint], "type": message.type.decode(), "body": message.body()})
            previous = message
    return groups


def encoded_sent(seq: int, sends: list[tuple[str, Message]]) -> list[bytes]:
    """``sent_records`` as the channel holds them (``encode_round_record``): a member writes one every round of every
    election."""
    return [encode_round_record(record) for record in sent_records(seq, sends)]


def encoded_received(message: Message, sender_b64: bytes) -> bytes:
    """A received peer message as an /input item holds it: its fields (``Message.body``, the claims section with
    them) and the connection's routing id in base64 (``sender_b64``, ASCII), encoded by ``encode_round_record``."""
    return b'{"kind":"receive","type":"%s","message":%s,"sender_b64":"%s"}' % (
        message.type, encode_round_record(message.body()), sender_b64)


def recorded_body(record: dict[str, Any]) -> dict[str, Any]:
    """A /sent record's message fields as the message's instance dict holds them (claims as ``Claim``)."""
    body = record["body"]
    if "claims" in body:  # rules 8: JSON holds the claims as lists
        body = {**body, "claims": tuple([Claim(*claim) for claim in body["claims"]])}
    return body


# --- /events, /rejects, /control ---------------------------------------------------------------

def event_record(seq: int, event: MemberEvent) -> dict[str, Any]:
    return {"input_seq": seq, "kind": event.kind, "data": event.data}


def recorded_event(record: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    return record["kind"], record["data"]


def reject_record(reason: str, detail: str, frames_b64: list[str]) -> dict[str, Any]:
    return {"reason": reason, "detail": detail[:200], "frames_b64": frames_b64}


def control_record(request_type: bytes, request: dict[str, Any], reply_kind: str,
                   reply: dict[str, Any]) -> dict[str, Any]:
    return {"request_type": request_type.decode(), "request": request, "reply_kind": reply_kind, "reply": reply}
