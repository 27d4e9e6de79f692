"""Shared test helpers: programmatic scenarios on random graphs, and the slow marker."""

from __future__ import annotations

import os

import numpy as np
import pytest

from leader_elect.core import topology
from leader_elect.core.excitation import Excitation
from leader_elect.core.scenario import MemberSpec, Scenario
from leader_elect.ops import ports
from leader_elect.sim import graphs


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run the long soak versions")


#: Tests that build network namespaces run one after another, in one xdist group (``--dist loadgroup``).
TOGETHER = {"test_partition_netns.py": "netns"}


def pytest_configure(config: pytest.Config) -> None:
    """In a parallel run (pytest-xdist), each worker picks ports from a range of its own (ops/ports.py), so
    that two tests starting members at once never choose the same port."""
    # The suite starts hundreds of Python processes (members, launchers, the command itself). Where
    # PYTHONDONTWRITEBYTECODE is set (this CI image sets it), each compiled the package anew, about 0.1 s of CPU
    # each; without it the first writes __pycache__ and the others read it.
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    worker, count = os.environ.get("PYTEST_XDIST_WORKER"), os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if worker is None or count is None or ports.PORTS_ENV in os.environ:
        return
    low, high = ports.port_range()
    share = (high - low + 1) // int(count)
    first = low + int(worker.removeprefix("gw")) * share
    os.environ[ports.PORTS_ENV] = f"{first}-{first + share - 1}"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The slow soak versions skipped unless asked; the network-namespace tests together (``TOGETHER``). Every
    other test, with processes or without, goes to whichever worker is free: the process tests are checked
    under two busy loops, which load the machine more than a second test beside them does."""
    for item in items:
        group = TOGETHER.get(item.path.name)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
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


def side_by_side(scenarios: list[Scenario]) -> tuple[Scenario, list[slice]]:
    """Scenarios of one horizon and no events as one scenario, each its own network that hears no other, and
    the columns of each in its trajectory. A step of the array simulator is a few numpy calls whatever the
    size, so a dozen small scenarios run in about the time of one; each sees the same law on the same graph
    (its sums are the same terms, maybe added in another order: equal up to rounding)."""
    import dataclasses

    assert len({s.horizon for s in scenarios}) == 1 and not any(s.events for s in scenarios)
    members: list[MemberSpec] = []
    structure: dict[str, frozenset[str]] = {}
    columns: list[slice] = []
    for number, scenario in enumerate(scenarios):
        tag = f"s{number}"
        columns.append(slice(len(members), len(members) + len(scenario.members)))
        members += [dataclasses.replace(m, name=f"{tag}.{m.name}", network=tag) for m in scenario.members]
        structure.update({f"{tag}.{name}": frozenset(f"{tag}.{j}" for j in linked)
                          for name, linked in scenario.structure.items()})
    return Scenario(name="side-by-side", horizon=scenarios[0].horizon, members=tuple(members),
                    structure=structure), columns
