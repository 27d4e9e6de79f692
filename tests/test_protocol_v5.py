"""Protocol v5 (docs/PROTOCOL.md): one ESTIMATES frame carries every election's estimate, HELLO and BYE name
the sender's ID in each election, and everything is decoded as strictly as before."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leader_elect.core import protocol, wire
from leader_elect.core.elections import merge
from leader_elect.core.inputs import Receive, read_input
from leader_elect.core.protocol import (
    CLAIM_FIELDS,
    ELECTION_FIELDS,
    ENDPOINT_LENGTH,
    ESTIMATE_HEAD,
    MAX_CLAIMS,
    MAX_ELECTIONS,
    MAX_EXPECT,
    MAX_HOPS,
    MAX_ID,
    MEMBER_FIELDS,
    MEMBERSHIP_HEAD,
    NAME_LENGTH,
    SECTION_ELECTION,
    SECTION_HEAD,
    SECTION_MEMBERSHIP,
    Advert,
    Bye,
    Claim,
    Digest,
    ElectionAdvert,
    Estimate,
    Estimates,
    Farewell,
    Greeting,
    Hello,
    ProtocolError,
    body_json,
    decode,
    encode,
    from_body,
    member_messages,
)
from leader_elect.record.reader import decode_json
from leader_elect.record.records import encoded_received

A = "tcp://127.0.0.1:7701"
B = "tcp://127.0.0.1:7702"
#: id, tick, x, low present, low, low_from, low_tick, low_hops, ceiling, ceiling_tick, ceiling_hops, flags,
#: generation, claims
GOOD = (3, 9, 3.5, 1, 2.5, 2, 8, 1, 2, 8, 1, 0, 0, 0)


def section(fields: tuple = GOOD, name: bytes = b"default", claims: bytes = b"", kind: int = SECTION_ELECTION) \
        -> bytes:
    payload = NAME_LENGTH.pack(len(name)) + name + ELECTION_FIELDS.pack(*fields) + claims
    return SECTION_HEAD.pack(kind, len(payload)) + payload


def frame(*sections: bytes, endpoint: bytes = A.encode(), head: bytes = ESTIMATE_HEAD) -> bytes:
    return head + ENDPOINT_LENGTH.pack(len(endpoint) % 65536) + endpoint + b"".join(sections or (section(),))


def with_field(index: int, value: object) -> tuple:
    return tuple(value if i == index else v for i, v in enumerate(GOOD))


def test_the_estimates_of_several_elections_travel_in_one_frame() -> None:
    first = Estimate(3, A, 17, 3.25)
    second = Estimate(9, A, 17, 4.0, 4.0, 4, 16, 2, 4, 16, 2).fenced(5, (Claim(4, 16, 2, 5, 18),))
    relayed = Estimate(1000, A, 17, 2.0).relayed()
    message = Estimates(A, (("default", first), ("backups", second), ("db.shard-2", relayed)))
    frames = encode(message)
    assert len(frames) == 1 and frames[0].startswith(ESTIMATE_HEAD)
    decoded = decode(frames)
    assert decoded == message
    assert member_messages(decoded) == [("default", first), ("backups", second), ("db.shard-2", relayed)]
    assert member_messages(decoded)[2][1].relay and not member_messages(decoded)[0][1].relay
    assert decode([frame()]) == Estimates(A, (("default", Estimate(3, A, 9, 3.5, 2.5, 2, 8, 1, 2, 8, 1)),))


def test_greetings_farewells_and_adverts_name_their_elections() -> None:
    for message, parts in (
            (Greeting(A, True, {"default": 3, "backups": 9}), [("default", Hello(3, A, True)),
                                                               ("backups", Hello(9, A, True))]),
            (Farewell(A, {"backups": 9}), [("backups", Bye(9, A))]),
            (ElectionAdvert("backups", 9, A, 4, "http://db-4"), [("backups", Advert(9, A, 4, "http://db-4"))])):
        assert decode(encode(message)) == message
        assert member_messages(decode(encode(message))) == parts


def test_the_elections_merge_into_one_message_per_neighbour_and_kind() -> None:
    one, two = Estimate(3, A, 17, 3.0), Estimate(9, A, 17, 4.0)
    sends = merge(A, [("default", [(B, one), ("tcp://c:1", one), (B, Hello(3, A, False))]),
                      ("backups", [(B, two), (B, Hello(9, A, True)), (B, Bye(9, A)),
                                   (B, Advert(9, A, 4, "x"))])])
    assert sends == [(B, Estimates(A, (("default", one), ("backups", two)))),
                     ("tcp://c:1", Estimates(A, (("default", one),))),
                     (B, Greeting(A, True, {"default": 3, "backups": 9})),
                     (B, ElectionAdvert("backups", 9, A, 4, "x")),
                     (B, Farewell(A, {"backups": 9}))]
    same = merge(A, [("default", [(B, one), ("tcp://c:1", one)])])
    assert same[0][1] is same[1][1]  # one object for neighbours that get the same: encoded once


def test_a_section_of_a_kind_not_known_is_skipped() -> None:
    raw = frame(section(), SECTION_HEAD.pack(99, 3) + b"new", section(name=b"b"))
    assert [name for name, _ in member_messages(decode([raw]))] == ["default", "b"]


def membership(expect: int = 5, *entries: tuple[int, int, int]) -> bytes:
    payload = MEMBERSHIP_HEAD.pack(expect, len(entries)) + b"".join(MEMBER_FIELDS.pack(*e) for e in entries)
    return SECTION_HEAD.pack(SECTION_MEMBERSHIP, len(payload)) + payload


def test_the_membership_digest_travels_once_a_frame_and_comes_back_as_sent() -> None:
    digest = Digest(5, ((7, 100, 0), (2**64 - 1, MAX_ID, MAX_HOPS)))
    sent = Estimates(A, (("default", Estimate(3, A, 10, 3.0)),), digest)
    assert decode(encode(sent)) == sent
    assert decode([frame(section(), membership(5, (7, 100, 0)))]).members == Digest(5, ((7, 100, 0),))
    assert decode([frame(section())]).members is None  # a member without --expect sends none


@pytest.mark.parametrize(("raw", "reason"), [
    (b"hello", "frame-count"),  # one frame that is not an estimate
    (b"LE/2E" + bytes(80), "version"),
    (b"LE/3E" + bytes(80), "version"),
    (b"LE/4E" + bytes(80), "version"),  # a member of one election: refused, counted
    (b"LE/5H" + bytes(80), "frame-count"),
    (frame()[:6], "size"),
    (frame(endpoint=b"tcp://" + b"x" * 1100), "size"),
    (frame()[:-3], "section"),  # a section longer than what is left
    (frame(section()) + b"\x01", "section"),  # less than a head
    (frame(section(name=b"")), "election"),
    (frame(section(name=b"-x")), "election"),
    (frame(section(name=b"\xff")), "election"),
    (frame(section(), section()), "elections"),  # one election twice
    (frame(*[section(name=b"e%d" % i) for i in range(MAX_ELECTIONS + 1)]), "elections"),
    (frame(section(with_field(0, 0))), "id"),
    (frame(section(with_field(0, MAX_ID + 1))), "id"),
    (frame(section(with_field(1, MAX_ID + 1))), "tick"),
    (frame(section(with_field(2, math.inf))), "x"),
    (frame(section(with_field(2, math.nan))), "x"),
    (frame(section(with_field(3, 2))), "low"),
    (frame(section(with_field(3, 0))), "low"),  # absent, but its eight bytes are not zero
    (frame(section(with_field(4, -math.inf))), "low"),
    (frame(section(with_field(5, MAX_ID + 1))), "low_from"),
    (frame(section(with_field(6, MAX_ID + 1))), "low_tick"),
    (frame(section(with_field(7, MAX_HOPS + 1))), "low_hops"),
    (frame(section(with_field(8, MAX_ID + 1))), "ceiling"),
    (frame(section(with_field(9, MAX_ID + 1))), "ceiling_tick"),
    (frame(section(with_field(10, MAX_HOPS + 1))), "ceiling_hops"),
    (frame(section(with_field(11, 2))), "flags"),
    (frame(SECTION_HEAD.pack(SECTION_MEMBERSHIP, 1) + b"x"), "membership"),  # shorter than its head
    (frame(membership(5, (1, 1, 0)), membership(5, (2, 1, 0))), "membership"),  # two in one frame
    (frame(membership(0)), "membership"),  # expect 0
    (frame(membership(MAX_EXPECT + 1)), "membership"),
    (frame(membership(5, (0, 1, 0))), "membership"),  # key 0
    (frame(membership(5, (1, MAX_ID + 1, 0))), "membership"),
    (frame(membership(5, (1, 1, MAX_HOPS + 1))), "membership"),
    (frame(membership(5, (1, 1, 0), (1, 2, 0))), "membership"),  # one member twice
    (frame(SECTION_HEAD.pack(SECTION_MEMBERSHIP, 21) + MEMBERSHIP_HEAD.pack(5, 1) + MEMBER_FIELDS.pack(1, 1, 0)[:-1]),
     "membership"),  # an entry cut short
    (frame(section(with_field(13, 2), claims=CLAIM_FIELDS.pack(3, 1, 0, 1, 1))), "claims"),  # two said, one there
    (frame(section(with_field(13, MAX_CLAIMS + 1))), "claims"),
    (frame(section(with_field(12, 2**60))), "generation"),
    (frame(section(with_field(13, 1), claims=CLAIM_FIELDS.pack(0, 1, 0, 1, 1))), "id"),  # a claim by no member
    (frame(endpoint=b"udp://a:1"), "endpoint"),
    (frame(endpoint=b"tcp://\xff\xfe"), "endpoint"),
    (frame(endpoint=b"tcp://" + b"x" * 260), "endpoint"),
    (frame(endpoint=b""), "endpoint"),
])
def test_a_bad_estimates_frame_is_refused_with_its_reason(raw: bytes, reason: str) -> None:
    with pytest.raises(ProtocolError) as error:
        decode([raw])
    assert error.value.reason == reason


def test_an_absent_low_is_exactly_zero_and_reads_as_none() -> None:
    assert member_messages(decode([frame(section(with_field(3, 0)[:4] + (0.0,) + GOOD[5:]))]))[0][1].low is None
    with pytest.raises(ProtocolError):  # -0.0 is not eight zero bytes
        decode([frame(section(with_field(3, 0)[:4] + (-0.0,) + GOOD[5:]))])


def test_a_relay_flag_is_recorded_and_read_back_only_when_set() -> None:
    relayed = Estimate(9, A, 3, 2.0).relayed()
    assert json.loads(body_json(relayed))["relay"] is True
    assert "relay" not in json.loads(body_json(Estimate(9, A, 3, 2.0)))
    assert from_body(Estimate, json.loads(body_json(relayed))) == relayed
    with pytest.raises(ProtocolError) as error:
        from_body(Estimate, {**json.loads(body_json(relayed)), "relay": False})
    assert error.value.reason == "relay"


_IDS = st.integers(1, MAX_ID)
_TICKS = st.integers(0, MAX_ID)
_HOPS = st.integers(0, MAX_HOPS)
_VALUES = st.floats(allow_nan=False, allow_infinity=False)
_ENDPOINTS = st.text(max_size=40).map(lambda text: "tcp://" + text)
_ESTIMATES = st.builds(Estimate, _IDS, st.just(A), _TICKS, _VALUES, st.one_of(st.none(), _VALUES),
                       st.integers(0, MAX_ID), _TICKS, _HOPS, st.integers(0, MAX_ID), _TICKS, _HOPS)
_CLAIMS = st.lists(st.builds(Claim, _IDS, _TICKS, _HOPS, st.integers(0, MAX_ID), st.integers(0, 2**16 - 1)),
                   max_size=MAX_CLAIMS).map(tuple)
#: With a claims section as often as without, relayed or not, and claim ticks unrelated to the estimate's.
_FENCED = st.one_of(_ESTIMATES, st.builds(lambda estimate, generation, claims, relay: (
    estimate.fenced(generation, claims).relayed() if relay else estimate.fenced(generation, claims)),
    _ESTIMATES, st.integers(0, MAX_ID), _CLAIMS, st.booleans()))
_NAMES = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}", fullmatch=True)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(_NAMES, _FENCED), max_size=6, unique_by=lambda pair: pair[0]))
def test_every_valid_estimates_frame_round_trips_and_is_recorded_as_replay_reads_it(
        elections: list[tuple[str, Estimate]]) -> None:
    message = Estimates(A, tuple(elections))
    decoded = decode(encode(message))
    assert decoded == message
    for (_, sent), (_, received) in zip(elections, member_messages(decoded), strict=True):
        item = decode_json(encoded_received(received, b"AA=="))  # the /input item the sink writes
        assert read_input(item) == Receive(received)  # what replay feeds again
        assert vars(read_input(item).message) == vars(received) == vars(sent) == sent.body()


@settings(max_examples=800, deadline=None)
@given(st.binary(min_size=ELECTION_FIELDS.size, max_size=ELECTION_FIELDS.size + 80))
def test_a_random_section_is_refused_or_is_what_the_field_checks_accept(rest: bytes) -> None:
    """The binary decoder's shortcut accepts nothing that the JSON field checks would refuse."""
    payload = NAME_LENGTH.pack(1) + b"a" + rest
    try:
        message = decode([frame(SECTION_HEAD.pack(SECTION_ELECTION, len(payload)) + payload)])
    except ProtocolError:
        return
    ((_, estimate),) = member_messages(message)
    fields = {name: estimate.body()[name] for name in protocol.field_names(Estimate)}
    assert wire.from_fields(Estimate, fields) == Estimate.of(*fields.values())
    assert all(math.isfinite(v) for v in (estimate.x, estimate.low) if v is not None)


def test_the_documented_layout_is_the_codec_s() -> None:
    documented = "<QQdBdQQHQQHBQB"
    assert ELECTION_FIELDS.format == documented and CLAIM_FIELDS.format == "<QQHQH"
    assert ESTIMATE_HEAD == b"LE/5E" and ELECTION_FIELDS.size == 79
    text = (Path(__file__).parents[1] / "docs" / "PROTOCOL.md").read_text()
    assert f"`{documented}`" in text and "`<QQHQH`" in text


def test_what_claims_to_be_a_peer_message_is_never_answered_and_nothing_else_is_missed() -> None:
    from leader_elect.node.daemon import _unanswered

    assert _unanswered([ESTIMATE_HEAD + b"short"]) and _unanswered([b"LE/2E"])
    assert _unanswered([b"LE/5", b"HELLO", b"{"]) and _unanswered([b"LE/4", b"ESTIMATE", b"{}"])
    assert _unanswered([b"LE/5", b"ADVERT", b"{"])
    assert not _unanswered([b"hello"]) and not _unanswered([b"LE/5", b"LEADER?", b"{"])
    assert not _unanswered([])  # a REQ envelope with nothing after it: answered (frame-count)


def test_the_largest_frame_a_member_sends_passes_its_neighbour_s_socket() -> None:
    """128 elections of 64-character names, each relaying 8 claims, a full membership digest, from the longest
    endpoint (4-byte characters): one frame that a member's ROUTER takes (ZMQ_MAXMSGSIZE, node/transport.py)
    and decodes as sent. At the socket's former 64 KiB it was dropped unseen, and the neighbour lost us."""
    import zmq

    from leader_elect.core.protocol import MAX_ELECTION_CHARS, MAX_ENDPOINT_CHARS, MAX_HOLD_TICKS
    from leader_elect.node.transport import MAX_MESSAGE_BYTES

    endpoint = "tcp://" + "\U0001f600" * (MAX_ENDPOINT_CHARS - len("tcp://:7700")) + ":7700"
    claims = tuple(Claim(origin, MAX_ID, MAX_HOPS - 1, MAX_ID, MAX_HOLD_TICKS) for origin in range(1, MAX_CLAIMS + 1))
    fields = (MAX_ID, endpoint, MAX_ID, 1.5, 1.25, MAX_ID, MAX_ID, MAX_HOPS, MAX_ID, MAX_ID, MAX_HOPS)
    elections = tuple((f"{j}".ljust(MAX_ELECTION_CHARS, "x"), Estimate(*fields).fenced(MAX_ID, claims))
                      for j in range(MAX_ELECTIONS))
    sent = Estimates(endpoint, elections, Digest(MAX_EXPECT, tuple((key, MAX_ID, MAX_HOPS)
                                                                   for key in range(1, MAX_EXPECT + 2))))
    [frame_sent] = encode(sent)
    assert len(frame_sent) > 64 * 1024
    context = zmq.Context()
    router, dealer = context.socket(zmq.ROUTER), context.socket(zmq.DEALER)
    try:
        router.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        port = router.bind_to_random_port("tcp://127.0.0.1")
        dealer.connect(f"tcp://127.0.0.1:{port}")
        dealer.send(frame_sent)
        assert router.poll(10_000), "the frame never arrived"
        _, frame_heard = router.recv_multipart()
        assert decode([frame_heard]) == sent
    finally:
        dealer.close(linger=0)
        router.close(linger=0)
        context.term()
