"""Port choice for local members: outside the ephemeral range, bindable, never handed out twice."""

from __future__ import annotations

import socket

import pytest

from leader_elect.ops import ports


def test_ports_are_new_bindable_and_below_the_ephemeral_range(monkeypatch) -> None:
    monkeypatch.delenv(ports.PORTS_ENV, raising=False)
    chosen = [ports.free_port() for _ in range(300)]
    assert len(set(chosen)) == len(chosen)
    low = ports.ephemeral_low()
    if low - 1 - ports.LOWEST_PORT >= 1000:
        assert all(ports.LOWEST_PORT <= port < low for port in chosen)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", chosen[-1]))


def test_a_port_in_use_is_never_chosen(monkeypatch) -> None:
    monkeypatch.delenv(ports.PORTS_ENV, raising=False)  # a parallel run's worker has a range of its own
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        monkeypatch.setattr(ports, "LOWEST_PORT", busy)
        monkeypatch.setattr(ports, "ephemeral_low", lambda: busy + 1001)
        assert all(ports.free_port() != busy for _ in range(50))


def test_a_range_given_in_the_environment_is_where_ports_are_chosen(monkeypatch) -> None:
    monkeypatch.setenv(ports.PORTS_ENV, "29000-29049")
    chosen = [ports.free_port() for _ in range(20)]
    assert all(29000 <= port <= 29049 for port in chosen) and len(set(chosen)) == 20
    for bad in ("29000", "a-b", "0-10", "30000-29000", "1-70000"):
        monkeypatch.setenv(ports.PORTS_ENV, bad)
        with pytest.raises(ValueError, match=ports.PORTS_ENV):
            ports.free_port()
