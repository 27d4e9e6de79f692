"""`simulate` and `tune`: the synchronous simulator and the excitation tuner."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ..core import defaults
from .app import JSON, app
from .common import emit, fail, load_spec, with_progress


@app.command()
def simulate(
    scenario: str = typer.Argument(..., help="Scenario TOML file (docs/SCENARIOS.md), or a shipped one by name: "
                                   "paper-scenario-1, paper-scenario-2, demo."),
    law: str = typer.Option("excited", "--law", help="excited (the paper's eq. s.xi) or max-consensus."),
    out: Path | None = typer.Option(None, "--out", help="Write the trajectory as CSV (t,member,x,M,mstar)."),
    plot: Path | None = typer.Option(None, "--plot", help="Write a PNG of the estimates with M* dashed."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    mcap: Path | None = typer.Option(None, "--mcap", help="Write the trajectory as MCAP /tick records "
                                     "(iteration t at t * 10 ms) for leader-elect analyze."),
) -> None:
    """Run a scenario in the synchronous simulator."""
    from ..sim.arrays import LAWS
    from ..sim.arrays import simulate as run
    from ..sim.report import write_csv, write_plot
    from ..sim.settling import summary

    if law not in LAWS:
        fail(f"--law {law!r} is not one of {', '.join(LAWS)}")
    parsed = load_spec(scenario)
    trajectory = with_progress(lambda progress: run(parsed, law, progress=progress), parsed.horizon, "simulating")  # type: ignore[arg-type]
    result = summary(trajectory)
    if out is not None:
        rows = write_csv(trajectory, out)
        result["csv"] = {"path": str(out), "rows": rows}
    if plot is not None:
        write_plot(trajectory, plot, parsed.name)
        result["plot"] = str(plot)
    if mcap is not None:
        from ..sim.export import write_trajectory

        result["mcap"] = {"path": str(mcap), "messages": write_trajectory(trajectory, parsed, mcap)}
    if emit(result, as_json, indent=2):
        return
    typer.echo(f"{parsed.name}: {trajectory.horizon} iterations, {len(trajectory.names)} members, law {law}")
    for change in result["changes"]:  # type: ignore[union-attr]
        settle = change["settle_iterations"]
        settled = f"within 1% after {settle}" if settle is not None else "never within 1%"
        readout = change["readout_iterations"]
        reads = f"readout right after {readout}" if readout is not None else "readout wrong at the end"
        typer.echo(f"  [{change['network']}] t={change['start']:>7}  M*={change['mstar']:g}  {settled}, {reads}, "
                   f"final error {change['final_error']:.3g}")
    for key in ("csv", "plot"):
        if key in result:
            typer.echo(f"  wrote {result[key]['path'] if key == 'csv' else result[key]}")  # type: ignore[index]


@app.command()
def tune(
    members: int = typer.Option(..., "--members", help="Number of members N."),
    diameter: int = typer.Option(..., "--diameter", help="Largest hop distance between two members."),
    max_id: int = typer.Option(..., "--max-id", help="Largest member ID in use."),
    kappa: float = typer.Option(defaults.KAPPA, "--kappa", help="k_i = kappa / |N_i|."),
    tick_ms: float = typer.Option(defaults.TICK_MS, "--tick-ms", help="Tick period, to express failover in seconds."),
    target: float = typer.Option(0.5, "--target-error", help="Largest settled error allowed, in IDs (< 1)."),
    design: str = typer.Option("momentum", "--design", help="momentum (adaptive, the default) or constant."),
    as_json: bool = JSON,
) -> None:
    """Find by simulation an excitation for a cluster, with its settled error and failover time."""
    from ..sim.tuning import TUNABLE
    from ..sim.tuning import tune as find

    if design not in TUNABLE:
        fail(f"--design {design!r} is not one of {', '.join(TUNABLE)}")

    if not 0 < target < 1:
        fail("--target-error must be in (0, 1): the readout needs an error under one ID")
    try:
        result = find(members, diameter, max_id, kappa, target, design=TUNABLE[design],
                      progress=None if as_json else (lambda line: typer.echo(f"  {line}", err=True)))
    except ValueError as error:
        fail(str(error))
    data = result.to_dict()
    data["tick_ms"] = tick_ms
    data["failover_s"] = None if result.failover_rounds is None else result.failover_rounds * tick_ms / 1000.0
    if emit(data, as_json, indent=2):
        return
    failover = "did not settle in the simulated horizon" if result.failover_rounds is None else \
        f"{result.failover_rounds} rounds = {data['failover_s']:.1f} s at {tick_ms:g} ms ticks"
    typer.echo(f"h = {result.excitation}, kappa = {kappa}")
    typer.echo(f"  settled error {result.settled_error:.3g} IDs (target {target}), failover 1 -> 2: {failover}")
    typer.echo(f"  config: h = {json.dumps(result.excitation)}")


@app.command()
def explore(
    seeds: int = typer.Option(200, "--seeds", min=1, help="How many schedules, seeds FIRST .. FIRST + SEEDS - 1."),
    first: int = typer.Option(0, "--first", min=0, help="The first seed."),
    seed: int | None = typer.Option(None, "--seed", min=0, help="Run this one schedule (a failing seed's replay)."),
    verbose: bool = typer.Option(False, "--verbose", help="Print every event and violation of each schedule."),
    as_json: bool = JSON,
) -> None:
    """Run seeded random schedules of real members on the virtual-time network and check every
    promise of a leader election (leader_elect/sim/schedules.py); exit 1 if any schedule broke one."""
    import time

    from ..sim.schedules import explore as run

    chosen = [seed] if seed is not None else list(range(first, first + seeds))
    started = time.perf_counter()
    outcomes = [run(s) for s in chosen]
    elapsed = time.perf_counter() - started
    failing = [o for o in outcomes if not o.ok]
    result = {"schedules": len(outcomes), "failing": [o.to_dict() for o in failing], "seconds": round(elapsed, 2),
              "virtual_s": round(sum(o.virtual_ms for o in outcomes) / 1000.0, 1),
              "checks": sum(o.checks for o in outcomes)}
    if verbose:
        result["outcomes"] = [o.to_dict() for o in outcomes]
    if not emit(result, as_json, indent=2):
        typer.echo(f"{len(outcomes)} schedules ({result['virtual_s']} s of virtual time, {result['checks']} checks) "
                   f"in {elapsed:.1f} s: {len(failing)} broke a promise")
        for outcome in outcomes if verbose else failing:
            typer.echo(f"  seed {outcome.seed}: {outcome.members} members, "
                       f"{'ok' if outcome.ok else f'{len(outcome.violations)} violations'}; replay: "
                       f"{outcome.replay_command()}")
            if verbose:
                for event in outcome.events:
                    typer.echo(f"    {event}")
            for violation in outcome.violations[:10]:
                typer.echo(f"    {violation.t_ms:.0f} ms {violation.kind}: {violation.detail}")
    raise typer.Exit(1 if failing else 0)
