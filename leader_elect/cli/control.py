"""Control commands: `leader`, `is-leader`, `status`, `set-id`, `watch` (docs/PROTOCOL.md)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer

from . import asking
from .app import CONNECT, JSON, KEY_NAME, KEYS, TIMEOUT, app
from .common import client_keys, fail, leader_line


@app.command()
def leader(endpoint: str = CONNECT, as_json: bool = JSON,
           timeout: float | None = typer.Option(None, "--timeout", help="Seconds to wait for the member's reply "
                                                "(default 2), or with --wait for a stable leader (default 30)."),
           wait: bool = typer.Option(False, "--wait", help="Block until the member reports a stable leader "
                                     "(exit 1 if it does not within --timeout)."),
           keys: Path | None = KEYS, key_name: str | None = KEY_NAME) -> None:
    """Print the leader as the member at ENDPOINT sees it."""
    asking.leader(endpoint, as_json, timeout, wait, keys, key_name)


@app.command("is-leader")
def is_leader(endpoint: str = CONNECT, timeout: float = TIMEOUT, keys: Path | None = KEYS,
              key_name: str | None = KEY_NAME,
              quiet: bool = typer.Option(False, "--quiet", help="Print nothing; the exit code says it.")) -> None:
    """Exit 0 if the member at ENDPOINT is the stable leader, 1 if it is not, 2 for bad input, 3 if unreachable."""
    asking.is_leader(endpoint, timeout, keys, key_name, quiet)


@app.command()
def status(endpoint: str = CONNECT, as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
           key_name: str | None = KEY_NAME) -> None:
    """Neighbours with their last estimates and ages, parameters, message and reject counts."""
    asking.status(endpoint, as_json, timeout, keys, key_name)


@app.command("step-down")
def step_down(endpoint: str = CONNECT,
              for_s: float = typer.Option(30.0, "--for", help="Seconds to stay out of the lead (at most a day)."),
              as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
              key_name: str | None = KEY_NAME) -> None:
    """Make the member at ENDPOINT give up leadership for a while without leaving; then it returns."""
    asking.step_down(endpoint, for_s, as_json, timeout, keys, key_name)


@app.command("set-id")
def set_id(new_id: str = typer.Argument(..., help="The new ID, an integer >= 1."), endpoint: str = CONNECT,
           as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
           key_name: str | None = KEY_NAME) -> None:
    """Change the ID of the member at ENDPOINT at run time."""
    asking.set_id(new_id, endpoint, as_json, timeout, keys, key_name)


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
