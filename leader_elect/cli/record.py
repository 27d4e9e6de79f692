"""`replay`, `analyze`, `logs recover`: recordings (docs/RECORDING.md)."""

from __future__ import annotations

from pathlib import Path

from .common import emit, fail, say, with_progress

#: Recordings smaller than this are read in a few seconds: no progress bar for them.
PROGRESS_BYTES = 20 * 2**20

def recover(path: Path, out: Path | None, as_json: bool) -> None:
    if not path.is_file():
        fail(f"{path}: no such file")
    from ..record.reader import recover as rewrite

    target = out or path.with_name(path.name.removesuffix(".mcap") + ".recovered.mcap")
    try:
        result = rewrite(path, target)
    except Exception as error:  # noqa: BLE001 - a file we cannot read at all
        fail(f"{path}: cannot recover: {error}", 1)
    emit(result, as_json, f"wrote {result['out']}: {result['messages']} messages ({result['note']})")


def _run_bytes(path: Path) -> int:
    """The size of a run's recordings: what the progress of reading them counts."""
    from ..record.reader import member_files

    return sum(file.stat().st_size for files in member_files(path).values() for file in files)


def replay(path: Path, as_json: bool) -> None:
    if not path.exists():
        fail(f"{path}: no such file or folder")
    from ..record.replay import replay as run

    try:
        result = with_progress(lambda progress: run(path, progress=progress), _run_bytes(path), "replaying",
                               at_least=PROGRESS_BYTES)
    except FileNotFoundError as error:
        fail(str(error))
    if not emit(result, as_json, indent=2):
        for member in result["members"]:
            verdict = "matches" if member["match"] else f"DIFFERS: {member['first_difference']}"
            say(f"{member['member']}: {member['ticks_replayed']} ticks, {member['inputs']} inputs, "
                       f"{member['messages_compared']} sent messages compared: {verdict}")
            for note in member["notes"]:
                say(f"  note: {note}")
    raise SystemExit(0 if result["match"] else 1)


def _window_time(text: str | None, flag: str, path: Path) -> float | None:
    """``--from``/``--to``: seconds from the run's first record (``90``, ``1.5``) or a wall-clock time
    (ISO 8601, ``2026-12-13T08:47:06`` local or with an offset, the members' log times)."""
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        pass
    from datetime import datetime

    from ..record.analysis import run_start_ns

    try:
        moment = datetime.fromisoformat(text)
    except ValueError:
        fail(f"{flag} {text!r}: give seconds from the run's start (for example 90) or an ISO time "
             "(for example 2026-12-13T08:47:06)")
    start = run_start_ns(path)
    if start is None:
        fail(f"{path}: no records to place {flag} against")
    return moment.timestamp() - start / 1e9


def analyze(path: Path, plot: Path | None, csv_out: Path | None, start: str | None, end: str | None,
            as_json: bool, election: str | None = None) -> None:
    if not path.exists():
        fail(f"{path}: no such file or folder")
    from ..record.analysis import analyze as run
    from ..record.analysis import write_csv
    from ..record.plot import write_plot

    try:
        window = _window_time(start, "--from", path), _window_time(end, "--to", path)
        result = with_progress(lambda progress: run(path, start_s=window[0], end_s=window[1], progress=progress,
                                                    election=election), _run_bytes(path), "reading",
                               at_least=PROGRESS_BYTES)
        # without --election, the leader timeline of every other election the run holds as well
        others = {} if election is not None else {
            name: run(path, start_s=window[0], end_s=window[1], election=name)
            for name in result["elections"] if name != result["election"]}
    except ValueError as error:
        fail(str(error))
    for other in others.values():
        other.pop("_series")
    result["other_elections"] = {name: other["changes"] for name, other in others.items()}
    if plot is not None:
        write_plot(result, plot)
    if csv_out is not None:
        write_csv(result, csv_out)
    result.pop("_series")
    if emit(result, as_json, indent=2):
        return
    low, high = result["window_s"]
    safety = result["safety"]
    where = "" if len(result["elections"]) < 2 else f", election {result['election']}"
    say(f"{result['path']}{where}: {len(result['members'])} members, {low:.1f} to {high:.1f} s; all agreed on "
        f"the right leader {result['agreed_fraction']:.1%} of the time")
    say(f"  safety: two members claiming the lead {safety['two_claims_s']:.3f} s, a departed leader named "
               f"stable {safety['departed_stable_s']:.3f} s, a wrong stable leader {safety['wrong_stable_s']:.3f} s, "
               f"longest without one stable leader {safety['longest_leaderless_s']:.3f} s "
               f"(components: {safety['components']})")
    for change in result["changes"]:
        agreed = change["agreed_after_s"]
        took = f"all named it stable after {agreed:.2f} s, residual error {change['residual_error']:.3g}" \
            if agreed is not None else "never all named it stable"
        ledger = change["safety"]
        say(f"  {change['t_s']:8.2f} s  leader {change['leader']}: {took}; two claims "
                   f"{ledger['two_claims_s']:.3f} s, departed named {ledger['departed_stable_s']:.3f} s, "
                   f"longest leaderless {ledger['longest_leaderless_s']:.3f} s")
    for member, counts in result["counts"].items():
        say(f"  {member}: {counts['ticks']} ticks, {counts['received']} received, {counts['sent']} sent, "
                   f"{counts['rejects']} rejects")
    for name, changes in result["other_elections"].items():
        timeline = ", ".join(f"{c['t_s']:.2f} s: {c['leader']}" for c in changes) or "no leader"
        say(f"  election {name} (analyze --election {name} for all of it): leader at {timeline}")
    for note in result["notes"]:
        say(f"  note: {note}")
