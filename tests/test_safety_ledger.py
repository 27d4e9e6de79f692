"""Unit tests of the safety ledger (leader_elect/core/safety.py): each broken promise is timed."""

from __future__ import annotations

from leader_elect.core.safety import SafetyLedger, components_of


def view(leader: int | None, stable: bool = True, claims: bool = False) -> dict:
    return {"leader": leader, "state": "stable" if stable else "electing", "is_leader": claims}


IDS = {"a": 1, "b": 2, "c": 3}


def test_agreement_breaks_nothing() -> None:
    ledger = SafetyLedger(grace_s=0.5)
    for t in range(5):
        ledger.observe(t * 0.25, [{"a", "b", "c"}], IDS, {"a": view(1, claims=True), "b": view(1), "c": view(1)})
    assert (ledger.two_claims_s, ledger.wrong_stable_s, ledger.longest_leaderless_s) == (0.0, 0.0, 0.0)


def test_two_claims_inside_a_component_count_but_not_across_components() -> None:
    ledger = SafetyLedger(grace_s=0.5)
    both = {"a": view(1, claims=True), "b": view(2, claims=True), "c": view(1)}
    ledger.observe(0.0, [{"a", "b", "c"}], IDS, both)
    ledger.observe(1.0, [{"a", "b", "c"}], IDS, both)
    assert ledger.two_claims_s == 1.0
    ledger.observe(2.0, [{"a", "c"}, {"b"}], IDS, both)  # partitioned: one leader per side is the promise
    assert ledger.two_claims_s == 1.0


def test_a_departed_leader_named_stable_counts_only_after_the_grace() -> None:
    ledger = SafetyLedger(grace_s=0.5)
    rest = {"b": 2, "c": 3}
    ledger.observe(0.0, [{"a", "b", "c"}], IDS, {"a": view(1, claims=True), "b": view(1), "c": view(1)})
    for t in (0.25, 0.5, 0.75, 1.0):  # a left at 0.25; b and c still name 1
        ledger.observe(t, [{"b", "c"}], rest, {"b": view(1), "c": view(1)})
    assert ledger.wrong_stable_s == 0.5  # from 0.75 (0.5 after the change) to 1.0, sampled at 0.75 and 1.0
    assert ledger.departed_stable_s == 0.5  # 1 is nobody's ID any more
    assert ledger.longest_leaderless_s == 1.0  # nobody claims: leaderless from the first sample without a


def test_a_non_minimum_leader_counts_as_wrong_not_as_leaderless() -> None:
    ledger = SafetyLedger(grace_s=0.0)
    ledger.observe(0.0, [{"a", "b"}], {"a": 1, "b": 2}, {"a": view(2), "b": view(2, claims=True)})
    ledger.observe(2.0, [{"a", "b"}], {"a": 1, "b": 2}, {"a": view(None, False), "b": None})
    assert ledger.wrong_stable_s == 0.0 and ledger.longest_leaderless_s == 2.0
    ledger.observe(3.0, [{"a", "b"}], {"a": 1, "b": 2}, {"a": view(2), "b": view(2, claims=True)})
    assert ledger.wrong_stable_s == 1.0 and ledger.longest_leaderless_s == 2.0


def test_components_of_the_live_members() -> None:
    edges = [("a", "b"), ("b", "c"), ("c", "d")]
    assert components_of(["a", "b", "c", "d"], edges) == [{"a", "b", "c", "d"}]
    assert components_of(["a", "c", "d"], edges) == [{"a"}, {"c", "d"}]


def test_a_live_but_wrong_leader_is_wrong_without_being_departed() -> None:
    ledger = SafetyLedger(grace_s=0.0)
    for t in (0.0, 1.0):
        ledger.observe(t, [{"a", "b", "c"}], IDS, {"a": view(2), "b": view(2, claims=True), "c": view(2)})
    assert (ledger.wrong_stable_s, ledger.departed_stable_s) == (1.0, 0.0)
