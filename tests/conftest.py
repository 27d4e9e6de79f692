"""Shared test helpers: programmatic scenarios on random graphs, and the slow marker."""

from __future__ import annotations

import numpy as np
import pytest

from leader_elect.core import topology
from leader_elect.core.excitation import Excitation
from leader_elect.core.scenario import MemberSpec, Scenario
from leader_elect.sim import graphs


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run the long soak versions")


#: Tests that bind ports without starting processes: with the process tests, so that no two tests of a
#: parallel run (pytest-xdist) ever pick ports at the same time.
BINDS_PORTS = ("test_api.py", "test_ports.py", "test_recording_limits.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The slow soak versions skipped unless asked; and every test that starts processes or binds ports in
    one xdist group (``--dist loadgroup``): one worker runs them one after another, as a serial run does,
    while the other workers run the pure tests. Timing-sensitive process tests then share the machine only
    with pure tests, which is less than the two busy loops they are checked under."""
    together = pytest.mark.xdist_group("processes")
    for item in items:
        if "processes" in item.keywords or item.path.name in BINDS_PORTS:
            item.add_marker(together)
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow soak version: run with --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def random_scenario(
    rng: np.random.Generator,
    excitation: Excitation | list[Excitation],
    start: str = "random",
    horizon: int = 5000,
    n: int | None = None,
) -> Scenario:
    """A random connected network with random admissible parameters and a chosen start.

    start: "below" (every x in [mu, M*)), "above" (x in (M*, 3 max M]), "consensual"
    (every x equal, below M*), or "random" (anywhere in [0, 3 max M]).
    """
    n = n if n is not None else int(rng.integers(6, 16))
    edges = graphs.random_connected(n, int(rng.integers(0, n)), rng)
    member_names = graphs.names(n)
    structure = topology.from_edges(member_names, edges)
    values = rng.choice(np.arange(2, 2 + max(58, 3 * n)), size=n, replace=False).astype(float)
    mstar = values.min()
    mu = rng.uniform(0.05, 1.0, size=n) * mstar
    if start == "below":
        x0 = rng.uniform(mu, mstar)
    elif start == "above":
        x0 = rng.uniform(mstar * 1.01, 3 * values.max(), size=n)
    elif start == "consensual":
        x0 = np.full(n, rng.uniform(mu.max(), mstar))
    else:
        x0 = rng.uniform(0, 3 * values.max(), size=n)
    signals = excitation if isinstance(excitation, list) else [excitation] * n
    members = tuple(
        MemberSpec(
            name=name,
            M=float(values[i]),
            mu=float(mu[i]),
            k=float(rng.uniform(0.2, 1.0) / len(structure[name])),
            h=signals[i],
            x0=float(x0[i]),
        )
        for i, name in enumerate(member_names)
    )
    return Scenario(name="random", horizon=horizon, members=members, structure=structure)
