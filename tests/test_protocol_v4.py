"""Protocol v4's ESTIMATE: one binary frame with its sections, decoded as strictly as the JSON messages
(docs/PROTOCOL.md)."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leader_elect.core import protocol
from leader_elect.core.protocol import (
    ENDPOINT_LENGTH,
    ESTIMATE_FIELDS,
    ESTIMATE_HEAD,
    MAX_CLAIMS,
    MAX_HOPS,
    MAX_ID,
    Claim,
    Estimate,
    ProtocolError,
    decode,
    encode,
    json_body,
)

A = "tcp://127.0.0.1:7701"
GOOD = (3, 9, 3.5, 1, 2.5, 2, 8, 1, 2, 8, 1)  # id, tick, x, low present, low, low_from, ... ceiling_hops


def frame(fields: tuple = GOOD, endpoint: bytes = A.encode(), head: bytes = ESTIMATE_HEAD, sections: bytes = b"") \
        -> bytes:
    return head + ESTIMATE_FIELDS.pack(*fields) + ENDPOINT_LENGTH.pack(len(endpoint) % 65536) + endpoint + sections


def with_field(index: int, value: object) -> tuple:
    return tuple(value if i == index else v for i, v in enumerate(GOOD))


def test_an_estimate_is_one_frame_that_decodes_to_the_same_message() -> None:
    for message in (Estimate(3, A, 17, 3.25), Estimate(3, A, MAX_ID, 1e-300, 0.5, MAX_ID, MAX_ID, MAX_HOPS, MAX_ID,
                                                       MAX_ID, MAX_HOPS), Estimate(1, "tcp://h\u00e9:1", 0, 2.0)):
        frames = encode(message)
        assert len(frames) == 1 and frames[0].startswith(ESTIMATE_HEAD)
        decoded = decode(frames)
        assert decoded == message and type(decoded.x) is float and (decoded.low is None) == (message.low is None)
    assert decode([frame()]) == Estimate(3, A, 9, 3.5, 2.5, 2, 8, 1, 2, 8, 1)


@pytest.mark.parametrize(("raw", "reason"), [
    (b"hello", "frame-count"),  # one frame that is not an estimate
    (b"LE/2E" + bytes(80), "version"),
    (b"LE/3E" + bytes(80), "version"),
    (b"LE/4H" + bytes(80), "frame-count"),
    (frame()[:40], "size"),
    (frame(endpoint=b"tcp://" + b"x" * 1100), "size"),
    (frame(with_field(0, 0)), "id"),
    (frame(with_field(0, MAX_ID + 1)), "id"),
    (frame(with_field(1, MAX_ID + 1)), "tick"),
    (frame(with_field(2, math.inf)), "x"),
    (frame(with_field(2, math.nan)), "x"),
    (frame(with_field(3, 2)), "low"),
    (frame(with_field(3, 0)), "low"),  # absent, but its eight bytes are not zero
    (frame(with_field(4, -math.inf)), "low"),
    (frame(with_field(4, math.nan)), "low"),  # each field is refused under its own name (docs/PROTOCOL.md)
    (frame(with_field(5, MAX_ID + 1)), "low_from"),
    (frame(with_field(6, MAX_ID + 1)), "low_tick"),
    (frame(with_field(7, MAX_HOPS + 1)), "low_hops"),
    (frame(with_field(8, MAX_ID + 1)), "ceiling"),
    (frame(with_field(9, MAX_ID + 1)), "ceiling_tick"),
    (frame(with_field(10, MAX_HOPS + 1)), "ceiling_hops"),
    (frame(endpoint=b"udp://a:1"), "endpoint"),
    (frame(endpoint=b"tcp://\xff\xfe"), "endpoint"),
    (frame(endpoint=b"tcp://" + b"x" * 260), "endpoint"),
    (frame(endpoint=b""), "endpoint"),
])
def test_a_bad_estimate_frame_is_refused_with_its_reason(raw: bytes, reason: str) -> None:
    with pytest.raises(ProtocolError) as error:
        decode([raw])
    assert error.value.reason == reason


def test_an_absent_low_is_exactly_zero_and_reads_as_none() -> None:
    assert decode([frame(with_field(3, 0)[:4] + (0.0,) + GOOD[5:])]).low is None
    with pytest.raises(ProtocolError):  # -0.0 is not eight zero bytes
        decode([frame(with_field(3, 0)[:4] + (-0.0,) + GOOD[5:])])


_IDS = st.integers(1, MAX_ID)
_TICKS = st.integers(0, MAX_ID)
_HOPS = st.integers(0, MAX_HOPS)
_VALUES = st.floats(allow_nan=False, allow_infinity=False)
_ENDPOINTS = st.text(max_size=40).map(lambda text: "tcp://" + text)
_ESTIMATES = st.builds(Estimate, _IDS, _ENDPOINTS, _TICKS, _VALUES, st.one_of(st.none(), _VALUES),
                       st.integers(0, MAX_ID), _TICKS, _HOPS, st.integers(0, MAX_ID), _TICKS, _HOPS)
_CLAIMS = st.lists(st.builds(Claim, _IDS, _TICKS, _HOPS, st.integers(0, MAX_ID), st.integers(0, 2**16 - 1)),
                   max_size=MAX_CLAIMS).map(tuple)
#: With a claims section as often as without, and its ticks unrelated to the estimate's (a fast path once
#: read the claim's tick into the estimate's).
_FENCED = st.one_of(_ESTIMATES, st.builds(lambda estimate, generation, claims: estimate.fenced(generation, claims),
                                          _ESTIMATES, st.integers(0, MAX_ID), _CLAIMS))


@settings(max_examples=500, deadline=None)
@given(_FENCED)
def test_every_valid_estimate_round_trips_and_is_recorded_as_the_json_encoder_writes_it(message: Estimate) -> None:
    decoded = decode(encode(message))
    assert decoded == message
    assert json_body(message) == protocol._ENCODER.encode(message.body()).encode()
    # what replay builds from the recorded fields is the message the member decoded
    rebuilt = protocol.from_body(Estimate, json.loads(json_body(message)))
    assert rebuilt == decoded
    # and however an Estimate is made, its instance dict is its fields (replay compares sends by it)
    made = Estimate.of(*list(message.body().values())[:11]).fenced(message.generation, message.claims)
    assert vars(decoded) == vars(rebuilt) == vars(message) == vars(made) == message.body()


@settings(max_examples=800, deadline=None)
@given(st.binary(min_size=ESTIMATE_FIELDS.size, max_size=ESTIMATE_FIELDS.size + 80))
def test_a_random_estimate_frame_is_refused_or_is_what_the_field_checks_accept(rest: bytes) -> None:
    """The binary decoder's shortcut accepts nothing that the JSON field checks would refuse."""
    try:
        message = decode([ESTIMATE_HEAD + rest])
    except ProtocolError:
        return
    assert protocol._from_fields(Estimate, message.body()) == message
    assert all(math.isfinite(v) for v in (message.x, message.low) if v is not None)


def test_the_documented_layout_is_the_codec_s() -> None:
    from pathlib import Path

    documented = "<4scQQdBdQQHQQHH"
    assert "<" + "4sc" + ESTIMATE_FIELDS.format.lstrip("<") + ENDPOINT_LENGTH.format.lstrip("<") == documented
    assert ESTIMATE_HEAD == b"LE/4E" and len(ESTIMATE_HEAD) + ESTIMATE_FIELDS.size + ENDPOINT_LENGTH.size == 76
    assert f"`{documented}`" in (Path(__file__).parents[1] / "docs" / "PROTOCOL.md").read_text()


def test_what_claims_to_be_a_peer_message_is_never_answered_and_nothing_else_is_missed() -> None:
    from leader_elect.node.daemon import _unanswered

    assert _unanswered([ESTIMATE_HEAD + b"short"]) and _unanswered([b"LE/2E"])
    assert _unanswered([b"LE/3", b"HELLO", b"{"]) and _unanswered([b"LE/3", b"ESTIMATE", b"{}"])
    assert not _unanswered([b"hello"]) and not _unanswered([b"LE/3", b"LEADER?", b"{"])
    assert not _unanswered([])  # a REQ envelope with nothing after it: answered (frame-count)
