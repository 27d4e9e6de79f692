"""`simulate`, `tune` and `explore`: the synchronous simulator, the excitation tuner, the schedule explorer."""

from __future__ import annotations

import json
from pathlib import Path

from .common import emit, fail, load_spec, say, with_progress


def simulate(scenario: str, law: str, out: Path | None, plot: Path | None, as_json: bool, mcap: Path | None) -> None:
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
    say(f"{parsed.name}: {trajectory.horizon} iterations, {len(trajectory.names)} members, law {law}")
    for change in result["changes"]:  # type: ignore[union-attr]
        settle = change["settle_iterations"]
        settled = f"within 1% after {settle}" if settle is not None else "never within 1%"
        readout = change["readout_iterations"]
        reads = f"readout right after {readout}" if readout is not None else "readout wrong at the end"
        say(f"  [{change['network']}] t={change['start']:>7}  M*={change['mstar']:g}  {settled}, {reads}, "
                   f"final error {change['final_error']:.3g}")
    for key in ("csv", "plot"):
        if key in result:
            say(f"  wrote {result[key]['path'] if key == 'csv' else result[key]}")  # type: ignore[index]


def tune(members: int, diameter: int, max_id: int, kappa: float, tick_ms: float, target: float, design: str,
         as_json: bool) -> None:
    from ..sim.tuning import TUNABLE
    from ..sim.tuning import tune as find

    if design not in TUNABLE:
        fail(f"--design {design!r} is not one of {', '.join(TUNABLE)}")

    if not 0 < target < 1:
        fail("--target-error must be in (0, 1): the readout needs an error under one ID")
    try:
        result = find(members, diameter, max_id, kappa, target, design=TUNABLE[design],
                      progress=None if as_json else (lambda line: say(f"  {line}", err=True)))
    except ValueError as error:
        fail(str(error))
    data = result.to_dict()
    data["tick_ms"] = tick_ms
    data["failover_s"] = None if result.failover_rounds is None else result.failover_rounds * tick_ms / 1000.0
    if emit(data, as_json, indent=2):
        return
    failover = "did not settle in the simulated horizon" if result.failover_rounds is None else \
        f"{result.failover_rounds} rounds = {data['failover_s']:.1f} s at {tick_ms:g} ms ticks"
    say(f"h = {result.excitation}, kappa = {kappa}")
    say(f"  settled error {result.settled_error:.3g} IDs (target {target}), failover 1 -> 2: {failover}")
    say(f"  config: h = {json.dumps(result.excitation)}")


def explore(seeds: int, first: int, seed: int | None, verbose: bool, as_json: bool) -> None:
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
        say(f"{len(outcomes)} schedules ({result['virtual_s']} s of virtual time, {result['checks']} checks) "
                   f"in {elapsed:.1f} s: {len(failing)} broke a promise")
        for outcome in outcomes if verbose else failing:
            say(f"  seed {outcome.seed}: {outcome.members} members, "
                       f"{'ok' if outcome.ok else f'{len(outcome.violations)} violations'}; replay: "
                       f"{outcome.replay_command()}")
            if verbose:
                for event in outcome.events:
                    say(f"    {event}")
            for violation in outcome.violations[:10]:
                say(f"    {violation.t_ms:.0f} ms {violation.kind}: {violation.detail}")
    raise SystemExit(1 if failing else 0)
