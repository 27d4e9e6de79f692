"""The typer application and the options the control commands share."""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Dynamic leader election by minimum sharing.")


@app.callback()
def _root() -> None:
    """Dynamic leader election by minimum sharing (the paper's excited update)."""


CONNECT = typer.Option(..., "--connect", help="A member's endpoint, tcp://HOST:PORT.")
TIMEOUT = typer.Option(2.0, "--timeout", help="Seconds to wait for the member's reply.")
JSON = typer.Option(False, "--json", help="Print JSON.")
KEYS = typer.Option(None, "--keys", help="Key directory (members run with --keys): our client key and the "
                    "members' public keys.")
KEY_NAME = typer.Option(None, "--key-name", help="Which client key in --keys (default: the only one).")
