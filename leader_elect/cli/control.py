"""Control commands: `leader`, `is-leader`, `status`, `set-id`, `watch` (docs/PROTOCOL.md)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer

from .common import (
    CONNECT,
    JSON,
    KEY_NAME,
    KEYS,
    TIMEOUT,
    app,
    client_keys,
    control_request,
    emit,
    fail,
    leader_line,
)

WAIT_POLL_S = 0.1


WAIT_TIMEOUT_S = 30.0


EXIT_NOT_LEADER = 1


EXIT_UNREACHABLE = 3


@app.command()
def leader(endpoint: str = CONNECT, as_json: bool = JSON,
           timeout: float | None = typer.Option(None, "--timeout", help="Seconds to wait for the member's reply "
                                                "(default 2), or with --wait for a stable leader (default 30)."),
           wait: bool = typer.Option(False, "--wait", help="Block until the member reports a stable leader "
                                     "(exit 1 if it does not within --timeout)."),
           keys: Path | None = KEYS, key_name: str | None = KEY_NAME) -> None:
    """Print the leader as the member at ENDPOINT sees it."""
    from ..core.protocol import LeaderRequest

    if not wait:
        view = control_request(endpoint, LeaderRequest(), timeout or 2.0, keys, key_name).data
        emit(view, as_json, leader_line(view))
        return
    deadline = time.monotonic() + (timeout if timeout is not None else WAIT_TIMEOUT_S)
    while True:
        remaining = deadline - time.monotonic()
        view = control_request(endpoint, LeaderRequest(), max(0.1, min(2.0, remaining)), keys, key_name).data
        if view["state"] == "stable":
            emit(view, as_json, leader_line(view))
            return
        if remaining <= 0:
            fail(f"no stable leader at {endpoint} within {timeout if timeout is not None else WAIT_TIMEOUT_S:g} s "
                 f"({leader_line(view)})", 1)
        time.sleep(min(WAIT_POLL_S, max(0.0, remaining)))


@app.command("is-leader")
def is_leader(endpoint: str = CONNECT, timeout: float = TIMEOUT, keys: Path | None = KEYS,
              key_name: str | None = KEY_NAME,
              quiet: bool = typer.Option(False, "--quiet", help="Print nothing; the exit code says it.")) -> None:
    """Exit 0 if the member at ENDPOINT is the stable leader, 1 if it is not, 2 for bad input, 3 if unreachable."""
    from ..core.protocol import LeaderRequest
    from ..node.client import Unreachable, request

    curve = client_keys(endpoint, keys, key_name)
    try:
        view = request(endpoint, LeaderRequest(), timeout, curve).data
    except Unreachable as error:
        if not quiet:
            typer.echo(f"error: {error}", err=True)
        raise typer.Exit(EXIT_UNREACHABLE) from None
    if not quiet:
        typer.echo(leader_line(view))
    raise typer.Exit(0 if view["is_leader"] else EXIT_NOT_LEADER)


@app.command()
def status(endpoint: str = CONNECT, as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
           key_name: str | None = KEY_NAME) -> None:
    """Neighbours with their last estimates and ages, parameters, message and reject counts."""
    from ..core.protocol import StatusRequest

    view = control_request(endpoint, StatusRequest(), timeout, keys, key_name).data
    if emit(view, as_json, indent=2):
        return
    typer.echo(leader_line(view))
    typer.echo(f"  endpoint {view['endpoint']}, tick {view['tick']}, uptime {view['uptime_s']:.1f} s")
    if view.get("joining"):  # older members do not report it
        typer.echo("  joining quietly: waiting for a neighbour's estimate to start from (docs/OPERATIONS.md)")
    for n in view["neighbours"]:
        estimate = "-" if n["estimate"] is None else f"{n['estimate']:.6g}"
        typer.echo(f"  neighbour {n['id']:>6} at {n['endpoint']}: estimate {estimate}, age {n['age_ms']:.0f} ms")
    p, c = view["parameters"], view["counters"]
    typer.echo(f"  parameters: h {p['excitation']}, kappa {p['kappa']}, k {p['k']:.4g}, mu {p['mu']}, "
               f"tick {p['tick_ms']:g} ms, staleness {p['staleness_ticks']} ticks, window {p['window']} ticks")
    typer.echo(f"  messages in {c['messages_in']}, out {c['messages_out']}, send drops {c['send_drops']}, "
               f"rejects {c['rejects_total']} {c['rejects'] or ''}")


@app.command("step-down")
def step_down(endpoint: str = CONNECT,
              for_s: float = typer.Option(30.0, "--for", help="Seconds to stay out of the lead (at most a day)."),
              as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
              key_name: str | None = KEY_NAME) -> None:
    """Make the member at ENDPOINT give up leadership for a while without leaving; then it returns."""
    from ..core.protocol import MAX_STEP_DOWN_S, StepDownRequest

    if not 0 < for_s <= MAX_STEP_DOWN_S:
        fail(f"--for must be in (0, {MAX_STEP_DOWN_S:g}] seconds, got {for_s!r}")
    reply = control_request(endpoint, StepDownRequest(for_s), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    emit(reply.data, as_json, f"member at {endpoint} steps down for {for_s:g} s, then takes id {reply.data['id']} "
                              "back")


@app.command("set-id")
def set_id(new_id: str = typer.Argument(..., help="The new ID, an integer >= 1."), endpoint: str = CONNECT,
           as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
           key_name: str | None = KEY_NAME) -> None:
    """Change the ID of the member at ENDPOINT at run time."""
    from ..core.protocol import SetIdRequest
    from ..node.settings import SettingsError, parse_id

    try:
        value = parse_id(new_id)
    except SettingsError as error:
        fail(str(error))
    reply = control_request(endpoint, SetIdRequest(value), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    emit(reply.data, as_json, f"member at {endpoint} now has id {value}")


@app.command()
def watch(endpoint: str = CONNECT, as_json: bool = JSON, timeout: float = TIMEOUT,
          count: int = typer.Option(0, "--count", help="Stop after this many changes (0: until interrupted)."),
          keys: Path | None = KEYS, key_name: str | None = KEY_NAME) -> None:
    """Stream leader changes of the member at ENDPOINT until interrupted."""
    from ..node.client import Unreachable
    from ..node.client import watch as subscribe

    curve = client_keys(endpoint, keys, key_name)
    seen = 0
    try:
        for reply in subscribe(endpoint, timeout, curve):
            line = json.dumps({"kind": reply.kind, **reply.data}) if as_json else \
                f"{time.strftime('%H:%M:%S')} {leader_line(reply.data)}"
            typer.echo(line)
            sys.stdout.flush()
            if reply.kind == "leader-changed":
                seen += 1
                if count and seen >= count:
                    return
    except Unreachable as error:
        fail(str(error), 1)
    except KeyboardInterrupt:
        return
