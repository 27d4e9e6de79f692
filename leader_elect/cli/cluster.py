"""`cluster` and `demo`: a local cluster of real member processes from a spec."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import JSON, app
from .common import emit, fail, load_spec

DEMO_SPEC = "demo"  # leader_elect/shipped/demo.toml


@app.command()
def cluster(
    spec: str = typer.Argument(..., help="Cluster spec: a scenario TOML with time in ticks, or `demo`."),
    log_dir: Path = typer.Option(Path("logs"), "--log-dir", help="Folder for this run's member configs and logs."),
    as_json: bool = JSON,
) -> None:
    """Start one real member process per member of SPEC, apply its events, print the leader timeline."""
    from ..ops.cluster import ClusterError, default_run_dir, print_summary, run_cluster

    parsed = load_spec(spec)
    echo = (lambda line: typer.echo(line, err=True)) if as_json else typer.echo
    try:
        summary = run_cluster(parsed, default_run_dir(parsed.name, log_dir), echo)
    except ClusterError as error:
        fail(str(error), 1)
    except KeyboardInterrupt:
        typer.echo("interrupted: every member process was stopped", err=True)
        raise typer.Exit(130) from None
    if not emit(summary, as_json, indent=2):
        print_summary(summary, echo)
    raise typer.Exit(0 if summary["ok"] else 1)


@app.command()
def demo(
    log_dir: Path = typer.Option(Path("logs"), "--log-dir", help="Folder for the run's member configs and logs."),
    as_json: bool = JSON,
) -> None:
    """Run the shipped demo spec (leader_elect/shipped/demo.toml): 8 real members, a crash, a join, an ID
    change, a leave."""
    cluster(DEMO_SPEC, log_dir, as_json)
