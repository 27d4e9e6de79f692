"""Every control request gets exactly one reply within the timeout: bad ones an ``error`` saying why.

A real member process, asked over REQ (one request, one reply: a missing reply would hang
the socket) and over DEALER (where a second reply would show up).
"""

from __future__ import annotations

import json

import pytest
import zmq

from leader_elect.core.protocol import ESTIMATE_HEAD, TAG, TAG_V2, Estimate, Hello, body_json
from leader_elect.ops.local import LocalCluster, LocalMember, send_and_count

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


REPLY_TIMEOUT_MS = 10_000

BAD_REQUESTS = {
    "set-id-zero": ([TAG, b"SET-ID", b'{"id": 0}'], "id"),
    "set-id-string": ([TAG, b"SET-ID", b'{"id": "4"}'], "id"),
    "set-id-boolean": ([TAG, b"SET-ID", b'{"id": true}'], "id"),
    "set-id-fraction": ([TAG, b"SET-ID", b'{"id": 2.5}'], "id"),
    "set-id-too-big": ([TAG, b"SET-ID", b'{"id": 9007199254740993}'], "id"),
    "set-id-extra-field": ([TAG, b"SET-ID", b'{"id": 4, "force": true}'], "fields"),
    "set-id-missing-field": ([TAG, b"SET-ID", b"{}"], "fields"),
    "leader-with-a-field": ([TAG, b"LEADER?", b'{"verbose": 1}'], "fields"),
    "status-not-json": ([TAG, b"STATUS?", b"status please"], "json"),
    "watch-an-array": ([TAG, b"WATCH", b"[]"], "json"),
    "unknown-type": ([TAG, b"RESIGN", b"{}"], "type"),
    "old-version": ([b"LE/0", b"LEADER?", b"{}"], "version"),
    "two-frames": ([TAG, b"LEADER?"], "frame-count"),
    "one-frame": ([b"LEADER?"], "frame-count"),
    "non-finite": ([TAG, b"SET-ID", b'{"id": NaN}'], "non-finite"),
    "step-down-zero": ([TAG, b"STEP-DOWN", b'{"for_s": 0}'], "for_s"),
    "step-down-a-week": ([TAG, b"STEP-DOWN", b'{"for_s": 604800}'], "for_s"),
}


@pytest.fixture(scope="module")
def member(tmp_path_factory: pytest.TempPathFactory) -> LocalMember:
    with LocalCluster(tmp_path_factory.mktemp("control")) as cluster:
        only = cluster.add(3, extra={"isolation_ticks": 70})  # alone, it leads itself after 0.7 s, not 3 s
        cluster.wait_for_leader(3, timeout=90)
        yield only


def _ask(endpoint: str, frames: list[bytes], kind: int) -> list[list[bytes]]:
    """Send one request; return every reply that arrives within the timeout (REQ: the first)."""
    socket = zmq.Context.instance().socket(kind)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(endpoint)
    try:
        socket.send_multipart(frames)
        replies = []
        if socket.poll(REPLY_TIMEOUT_MS):
            replies.append(socket.recv_multipart())
        if kind == zmq.DEALER and replies:
            while socket.poll(300):  # a second reply would arrive right behind the first
                replies.append(socket.recv_multipart())
        return replies
    finally:
        socket.close()


@pytest.mark.parametrize("case", sorted(BAD_REQUESTS))
@pytest.mark.parametrize("kind", [zmq.REQ, zmq.DEALER], ids=["req", "dealer"])
def test_a_bad_request_gets_one_error_reply_with_its_reason(member: LocalMember, case: str, kind: int) -> None:
    frames, reason = BAD_REQUESTS[case]
    replies = _ask(member.endpoint, frames, kind)
    assert len(replies) == 1, f"{case}: {len(replies)} replies"
    tag, message_type, body = replies[0]
    assert (tag, message_type) == (TAG, b"REPLY")
    reply = json.loads(body)
    assert reply["kind"] == "error" and reply["data"]["reason"] == reason, reply
    assert reply["data"]["error"].startswith(reason)


def test_the_member_is_unchanged_and_counted_every_bad_request(member: LocalMember) -> None:
    before = member.status()
    for frames, _ in BAD_REQUESTS.values():
        assert len(_ask(member.endpoint, frames, zmq.REQ)) == 1
    after = member.status()
    assert after["counters"]["rejects_total"] - before["counters"]["rejects_total"] == len(BAD_REQUESTS)
    assert after["member"] == 3 and after["leader"] == 3


def test_valid_requests_still_get_their_one_reply(member: LocalMember) -> None:
    replies = _ask(member.endpoint, [TAG, b"SET-ID", b'{"id": 3}'], zmq.REQ)
    assert len(replies) == 1
    assert json.loads(replies[0][2])["kind"] == "ok"
    watchers = [_ask(member.endpoint, [TAG, b"WATCH", b"{}"], zmq.DEALER) for _ in range(2)]
    assert all(json.loads(w[0][2])["kind"] == "watching" for w in watchers)


def test_peer_messages_and_replies_get_no_answer(member: LocalMember) -> None:
    """Peers never read what a member sends back, and answering a REPLY could start a loop."""
    for frames in ([TAG, b"ESTIMATE", b'{"id": 0}'], [TAG, b"REPLY", b'{"kind": "x"}'], [TAG, b"HELLO", b"{"],
                   [ESTIMATE_HEAD + b"short"], [b"LE/2E" + bytes(80)]):
        socket = zmq.Context.instance().socket(zmq.DEALER)
        socket.setsockopt(zmq.LINGER, 0)
        socket.connect(member.endpoint)
        try:
            socket.send_multipart(frames)
            assert not socket.poll(500), frames
        finally:
            socket.close()


def test_members_of_protocol_v2_are_refused_as_version_and_never_become_neighbours(member: LocalMember) -> None:
    """A v2 member's HELLO and ESTIMATE (three frames of JSON, tag LE/2) are counted, not misread."""
    other = "tcp://127.0.0.1:9"
    v2 = [[TAG_V2, b"HELLO", body_json(Hello(1, other, True))],
          [TAG_V2, b"ESTIMATE", body_json(Estimate(1, other, 5, 1.0))]]
    before, after = send_and_count(member, v2)
    assert after["counters"]["rejects"].get("version", 0) == before["counters"]["rejects"].get("version", 0) + 2
    assert other not in [n["endpoint"] for n in after["neighbours"]]
    assert after["leader"] == 3
    log = (member.workdir / f"member-{member.port}.log").read_text()  # the warning says what to do
    assert "another protocol version is sending to us" in log and "upgrade every member at once" in log
