"""docs/PROTOCOL.md is what an implementer in another language has: its numbers and rules are the code's.

Each test reads the document and checks one thing a third-party member or client depends on against the
code that does it (the STATUS? fields, on a real member: tests/test_observability.py)."""

from __future__ import annotations

import math
import re
from pathlib import Path

from leader_elect.core import defaults
from leader_elect.core.config import MemberConfig
from leader_elect.core.excitation import DEFAULT_MOMENTUM
from leader_elect.core.inputs import Receive, Tick
from leader_elect.core.member import ADVERT_TTL, Member
from leader_elect.core.news import NEWS_MEMORY_TICKS_PER_HOP
from leader_elect.core.protocol import MAX_ENDPOINT_CHARS, MAX_HOPS, Estimate, Hello
from leader_elect.core.wire import MAX_ADVERT_CHARS, MAX_BODY_BYTES, MAX_REPLY_BODY_BYTES
from leader_elect.node.control import MAX_WATCHERS, WATCH_LEASE_S
from leader_elect.node.transport import PEER_SEND_HWM

DOC = (Path(__file__).resolve().parents[1] / "docs" / "PROTOCOL.md").read_text()
A, B = "tcp://10.0.0.1:7700", "tcp://10.0.0.2:7700"


def said(pattern: str) -> str:
    """The first group of ``pattern`` in the document (whitespace in it matches any run of whitespace)."""
    match = re.search(pattern.replace(" ", r"\s+"), DOC)
    assert match, f"docs/PROTOCOL.md no longer says {pattern!r}"
    return match.group(1)


def test_the_defaults_a_third_party_member_must_share_are_the_code_s() -> None:
    assert float(said(r"Every tick \(default (\d+) ms")) == defaults.TICK_MS
    assert int(said(r"for more than `staleness_ticks` \(default (\d+)\)")) == defaults.STALENESS_TICKS
    assert float(said(r"mu in \(0, M\] \(default ([0-9.]+)\)")) == defaults.MU
    assert float(said(r"\(kappa = ([0-9.]+);")) == defaults.KAPPA
    assert int(said(r"Every `hello_every` ticks \(default (\d+)\)")) == defaults.HELLO_EVERY
    assert int(said(r"`listen_ticks` \(default (\d+)\) ticks")) == defaults.LISTEN_TICKS
    assert int(said(r"for `isolation_ticks` \(default (\d+)\)")) == defaults.ISOLATION_TICKS
    assert int(said(r"every `rest` ticks \(default (\d+)\)")) == defaults.rest_ticks_for(defaults.STALENESS_TICKS)
    assert int(said(r"within the last (\d+) hello periods")) == ADVERT_TTL


def test_the_momentum_formula_s_numbers_are_the_default_excitation_s() -> None:
    numbers = re.search(r"base ([0-9.e-]+), gain ([0-9.]+), ceiling ([0-9.]+), deadband ([0-9.]+)", DOC)
    assert numbers, "the momentum's numbers are no longer in docs/PROTOCOL.md"
    base, gain, ceiling, deadband = map(float, numbers.groups())
    assert (base, gain, ceiling, deadband) == (DEFAULT_MOMENTUM.base, DEFAULT_MOMENTUM.gain,
                                               DEFAULT_MOMENTUM.ceiling, DEFAULT_MOMENTUM.deadband)


def test_the_limits_are_the_code_s() -> None:
    assert int(said(r"a UTF-8 JSON object, at most (\d+) KiB")) * 1024 == MAX_BODY_BYTES
    assert int(said(r"a `REPLY`'s at most (\d+) KiB")) * 1024 == MAX_REPLY_BODY_BYTES
    assert int(said(r"a reply that would be over (\d+) KiB")) * 1024 == MAX_REPLY_BODY_BYTES
    assert int(said(r"`tcp://`, at most (\d+) characters")) == MAX_ENDPOINT_CHARS
    assert int(said(r"at most (\d+) printable characters")) == MAX_ADVERT_CHARS
    assert int(said(r"`low_hops` \| unsigned 16-bit, in \[0, (\d+)\]")) == MAX_HOPS
    assert int(said(r"News that would travel more than (\d+) hops")) == defaults.NEWS_HOPS
    memory = NEWS_MEMORY_TICKS_PER_HOP * defaults.NEWS_HOPS
    assert int(said(r"remembered for `staleness_ticks` \+ (\d+) ticks")) == memory
    assert int(said(r"ZeroMQ queues up to (\d+) per neighbour")) == PEER_SEND_HWM
    assert float(said(r"The subscription lasts `lease_s` \(([0-9.]+) s\)")) == WATCH_LEASE_S
    assert int(said(r"At most (\d+) watchers")) == MAX_WATCHERS


def test_the_first_update_s_previous_estimate_is_the_estimate_itself() -> None:
    """x(t-1) at the first update is x(t): the first push is the base alone."""
    member = Member(MemberConfig(7, A, initial_estimate=None, listen_ticks=0))
    step = member.step(Tick())
    assert step.tick is not None
    assert step.tick.h == DEFAULT_MOMENTUM.h(0, 7.0, 7.0)  # x(t) = x(t-1) = 7
    assert math.isclose(step.tick.h, math.log(1 + DEFAULT_MOMENTUM.base / 7.0), rel_tol=1e-9)  # push = base


def test_a_member_s_nth_tick_says_its_epoch_plus_n_its_quiet_join_included() -> None:
    """A neighbour that only says HELLO leaves a joiner listening for ``listen_ticks``; its first estimate
    then says epoch + listen_ticks + 1 (the ticks count from the epoch, listening or not), and every tick
    while it listened sent that neighbour a HELLO."""
    epoch, listen = 1_000_000, 4
    member = Member(MemberConfig(7, A, listen_ticks=listen, tick_epoch=epoch))
    member.step(Receive(Hello(5, B, False)))
    for tick in range(1, listen + 1):
        sends = member.step(Tick()).sends
        if tick < listen:
            assert [(to, type(m)) for to, m in sends] == [(B, Hello)], tick
    sent = [m for _, m in member.step(Tick()).sends if isinstance(m, Estimate)]
    assert sent and sent[0].tick == epoch + listen + 1


def test_each_estimate_field_out_of_range_is_refused_under_the_reason_the_table_gives_it() -> None:
    """The reasons of the "Strict decoding" table for an ESTIMATE's fields (tests/test_protocol_v4.py sends
    each as a frame)."""
    table = DOC[DOC.index("## Strict decoding"):]
    for reason in ("tick", "low_tick", "ceiling_tick", "low_hops", "ceiling_hops", "ceiling", "low_from", "x", "low"):
        assert re.search(rf"^\| [^|]*`{reason}`", table, re.M), reason


def test_the_membership_section_is_laid_out_as_the_document_says() -> None:
    import hashlib

    from leader_elect.core.config import MemberConfig as Config
    from leader_elect.core.membership import member_key
    from leader_elect.core.protocol import MAX_EXPECT, MAX_MEMBER_ENTRIES, MEMBER_FIELDS, MEMBERSHIP_HEAD

    assert said(r"E entries of (\d+) bytes each \(`([^`]+)`\)") == str(MEMBER_FIELDS.size)
    assert said(r"E entries of \d+ bytes each \(`([^`]+)`\)") == MEMBER_FIELDS.format
    assert MEMBERSHIP_HEAD.format == "<HH"
    assert int(said(r"`expect` \(unsigned 16-bit, in \[1, (\d+)\]")) == MAX_EXPECT
    assert int(said(r"an entry count E \(unsigned 16-bit, at most (\d+)\)")) == MAX_MEMBER_ENTRIES
    endpoint = "tcp://10.0.0.1:7700"
    assert "BLAKE2b with an 8-byte digest" in " ".join(DOC.split())
    assert member_key(endpoint) == int.from_bytes(hashlib.blake2b(endpoint.encode(), digest_size=8).digest(), "little")
    config = Config(1, endpoint, expect=5)
    in_flight = int(said(r"once it has run `announce_after` ticks \(`staleness_ticks` \+ N x \(rest \+ (\d)\)\)"))
    assert config.announce_after_ticks == config.staleness_ticks + 5 * (config.rest + in_flight)
