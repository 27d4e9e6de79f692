"""The Python API, used only through ``import leader_elect``: two members in this process's threads."""

from __future__ import annotations

import threading
import time

import pytest

import leader_elect
from leader_elect.ops.ports import free_port


class Recorded:
    def __init__(self) -> None:
        self.calls: list[tuple[str, object]] = []
        self.lock = threading.Lock()

    def add(self, what: str, value: object = None) -> None:
        with self.lock:
            self.calls.append((what, value))

    def callbacks(self) -> dict:
        return {"on_started_leading": lambda: self.add("started"), "on_stopped_leading": lambda: self.add("stopped"),
                "on_new_leader": lambda leader: self.add("new", leader)}

    def wait_for(self, call: tuple[str, object], timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if call in self.calls:
                    return
            time.sleep(0.02)
        raise AssertionError(f"no {call} within {timeout} s: {self.calls}")


def test_two_members_in_process_elect_call_back_and_stop_cleanly() -> None:
    a_end, b_end = f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}"
    a_calls, b_calls = Recorded(), Recorded()
    a = leader_elect.LeaderElection(3, a_end, **a_calls.callbacks()).start()
    # b, left alone below, leads itself after isolation_ticks: 70 (the least allowed) rather than 3 s of 300.
    b = leader_elect.LeaderElection(6, b_end, peers=[a_end], settings={"isolation_ticks": 70},
                                    **b_calls.callbacks()).start()
    try:
        assert a.wait_for_leader(timeout=60) == 3 and b.wait_for_leader(timeout=60) == 3
        a_calls.wait_for(("started", None))
        b_calls.wait_for(("new", 3))
        assert a.is_leader() and not b.is_leader() and b.leader() == 3
        assert ("started", None) not in b_calls.calls
        view = leader_elect.status(b_end)
        assert [n["id"] for n in view["neighbours"]] == [3] and leader_elect.leader(a_end)["is_leader"]
        a.stop()  # a leaves: it stops leading; b, alone, leads itself after isolation_ticks
        a_calls.wait_for(("stopped", None))
        b_calls.wait_for(("new", 6))
        b_calls.wait_for(("started", None))
        assert b.is_leader() and b.leader() == 6
        with pytest.raises(leader_elect.Unreachable):
            leader_elect.leader(a_end, 0.5)
    finally:
        a.stop()
        b.stop()
    b_calls.wait_for(("stopped", None))
    assert a_calls.calls.count(("started", None)) == 1


def test_bad_settings_are_refused_before_anything_starts() -> None:
    with pytest.raises(ValueError, match="member id"):
        leader_elect.LeaderElection(0, f"tcp://127.0.0.1:{free_port()}")
    with pytest.raises(ValueError, match="tcp://HOST:PORT"):
        leader_elect.LeaderElection(3, "localhost:1")


def test_an_election_object_follows_its_own_election_of_a_member_in_several() -> None:
    """``LeaderElection(ID, ..., election=NAME)``: the ID in that election, its leader and its callbacks, while the
    same daemons hold the default election (ranked the other way) beside it."""
    a_end, b_end = f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}"
    a_calls, b_calls = Recorded(), Recorded()
    a = leader_elect.LeaderElection(8, a_end, election="backups", settings={"id": 3}, **a_calls.callbacks()).start()
    b = leader_elect.LeaderElection(2, b_end, peers=[a_end], election="backups", settings={"id": 6},
                                    **b_calls.callbacks()).start()
    try:
        assert a.wait_for_leader(timeout=60) == 2 and b.wait_for_leader(timeout=60) == 2
        b_calls.wait_for(("started", None))
        a_calls.wait_for(("new", 2))
        assert b.is_leader() and not a.is_leader() and b.generation() is not None
        assert leader_elect.leader(a_end)["leader"] == 3  # the default election: 3 leads it
        assert ("started", None) not in a_calls.calls and ("new", 3) not in a_calls.calls
    finally:
        a.stop()
        b.stop()
    with pytest.raises(ValueError, match="given twice"):
        leader_elect.LeaderElection(8, a_end, election="backups", settings={"elections": {"backups": 9}})
