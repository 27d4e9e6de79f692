"""The ``leader-elect`` command line: a thin typer edge over the pure core.

Every command that prints a result has ``--json``. Bad input ends with one line on
stderr naming the file, the member and the rule, and exit code 2.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import NoReturn

import typer

from .errors import ScenarioError
from .scenario import load_scenario

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Dynamic leader election by minimum sharing.")

EXIT_BAD_INPUT = 2


@app.callback()
def _root() -> None:
    """Dynamic leader election by minimum sharing (the paper's excited update)."""


def fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    typer.echo(f"warning: {message}", err=True)


warnings.showwarning = _show_warning


@app.command()
def simulate(
    scenario: Path = typer.Argument(..., help="Scenario TOML file (docs/SCENARIOS.md)."),
    law: str = typer.Option("excited", "--law", help="excited (the paper's eq. s.xi) or max-consensus."),
    out: Path | None = typer.Option(None, "--out", help="Write the trajectory as CSV (t,member,x,M,mstar)."),
    plot: Path | None = typer.Option(None, "--plot", help="Write a PNG of the estimates with M* dashed."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Run a scenario in the synchronous simulator."""
    from .output import write_csv, write_plot
    from .simulator import LAWS
    from .simulator import simulate as run
    from .summary import summary

    if law not in LAWS:
        fail(f"--law {law!r} is not one of {', '.join(LAWS)}")
    try:
        parsed = load_scenario(scenario)
    except ScenarioError as error:
        fail(str(error))
    trajectory = _with_progress(lambda progress: run(parsed, law, progress=progress), parsed.horizon, as_json)  # type: ignore[arg-type]
    result = summary(trajectory)
    if out is not None:
        rows = write_csv(trajectory, out)
        result["csv"] = {"path": str(out), "rows": rows}
    if plot is not None:
        write_plot(trajectory, plot, parsed.name)
        result["plot"] = str(plot)
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    typer.echo(f"{parsed.name}: {trajectory.horizon} iterations, {len(trajectory.names)} members, law {law}")
    for change in result["changes"]:  # type: ignore[union-attr]
        settle = change["settle_iterations"]
        settled = f"within 1% after {settle} iterations" if settle is not None else "never within 1%"
        typer.echo(f"  [{change['network']}] t={change['start']:>7}  M*={change['mstar']:g}  {settled}, "
                   f"final error {change['final_error']:.3g}")
    for key in ("csv", "plot"):
        if key in result:
            typer.echo(f"  wrote {result[key]['path'] if key == 'csv' else result[key]}")  # type: ignore[index]


def _with_progress(job, total: int, quiet: bool):  # noqa: ANN001, ANN202
    """Run a long job with a progress bar on stderr (kept off stdout so --json stays clean)."""
    if total < 20000 or not sys.stderr.isatty():
        return job(None)
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task("simulating", total=total)
        return job(lambda done, _total: bar.update(task, completed=done))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
