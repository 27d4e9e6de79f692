"""`replay`, `analyze`, `logs recover`: recordings (docs/RECORDING.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import JSON, app
from .common import emit, fail

logs_app = typer.Typer(no_args_is_help=True, help="Inspect and mend MCAP recordings.")


app.add_typer(logs_app, name="logs")


@logs_app.command("recover")
def logs_recover(
    path: Path = typer.Argument(..., help="A (possibly truncated) recording."),
    out: Path | None = typer.Option(None, "--out", help="Where to write (default: PATH with .recovered.mcap)."),
    as_json: bool = JSON,
) -> None:
    """Rewrite a truncated recording as a valid indexed MCAP with every complete message."""
    from ..record.reader import recover

    if not path.is_file():
        fail(f"{path}: no such file")
    target = out or path.with_name(path.name.removesuffix(".mcap") + ".recovered.mcap")
    try:
        result = recover(path, target)
    except Exception as error:  # noqa: BLE001 - a file we cannot read at all
        fail(f"{path}: cannot recover: {error}", 1)
    emit(result, as_json, f"wrote {result['out']}: {result['messages']} messages ({result['note']})")


@app.command()
def replay(path: Path = typer.Argument(..., help="A run folder or one member's .mcap file."),
           as_json: bool = JSON) -> None:
    """Re-run every recorded member from its inputs; exit 0 only if every output matches bit for bit."""
    from ..record.replay import replay as run

    if not path.exists():
        fail(f"{path}: no such file or folder")
    try:
        result = run(path)
    except FileNotFoundError as error:
        fail(str(error))
    if not emit(result, as_json, indent=2):
        for member in result["members"]:
            verdict = "matches" if member["match"] else f"DIFFERS: {member['first_difference']}"
            typer.echo(f"{member['member']}: {member['ticks_replayed']} ticks, {member['inputs']} inputs, "
                       f"{member['messages_compared']} sent messages compared: {verdict}")
            for note in member["notes"]:
                typer.echo(f"  note: {note}")
    raise typer.Exit(0 if result["match"] else 1)


@app.command()
def analyze(
    path: Path = typer.Argument(..., help="A run folder, one member's .mcap, or a simulate --mcap file."),
    plot: Path | None = typer.Option(None, "--plot", help="PNG of every estimate over time, M* dashed."),
    csv_out: Path | None = typer.Option(None, "--csv", help="Long CSV: t_s,member,x,M,mstar,leader,stable."),
    as_json: bool = JSON,
) -> None:
    """Merge a run's members on one time axis: leader timeline, time to agree, errors, counts."""
    from ..record.analysis import analyze as run
    from ..record.analysis import write_csv, write_plot

    if not path.exists():
        fail(f"{path}: no such file or folder")
    try:
        result = run(path)
    except ValueError as error:
        fail(str(error))
    if plot is not None:
        write_plot(result, plot)
    if csv_out is not None:
        write_csv(result, csv_out)
    result.pop("_series")
    if emit(result, as_json, indent=2):
        return
    typer.echo(f"{result['path']}: {len(result['members'])} members over {result['duration_s']:.1f} s, "
               f"all agreed on the right leader {result['agreed_fraction']:.1%} of the time")
    for change in result["changes"]:
        agreed = change["agreed_after_s"]
        took = f"all agreed after {agreed:.2f} s, residual error {change['residual_error']:.3g}" \
            if agreed is not None else "never all agreed"
        typer.echo(f"  {change['t_s']:8.2f} s  M* = {change['mstar']:g}: {took}")
    for member, counts in result["counts"].items():
        typer.echo(f"  {member}: {counts['ticks']} ticks, {counts['received']} received, {counts['sent']} sent, "
                   f"{counts['rejects']} rejects")
    for note in result["notes"]:
        typer.echo(f"  note: {note}")
