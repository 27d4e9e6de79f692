"""`keys generate`: CurveZMQ key files (docs/SECURITY.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import JSON, app
from .common import emit, fail

keys_app = typer.Typer(no_args_is_help=True, help="CurveZMQ keys for --keys (docs/SECURITY.md).")


app.add_typer(keys_app, name="keys")


@keys_app.command("generate")
def keys_generate(
    directory: Path = typer.Argument(..., help="Key directory (made if missing)."),
    name: str = typer.Option(..., "--name", help="Key name: files NAME.key and NAME.key_secret."),
    endpoint: str | None = typer.Option(None, "--endpoint", help="A member key: the endpoint that member binds. "
                                        "Without it, a client key for operators' CLI calls."),
    as_json: bool = JSON,
) -> None:
    """Write a key pair. Copy every NAME.key to every member's key directory; keep NAME.key_secret private."""
    from ..node.keys import KeyFileError, generate
    from ..node.settings import SettingsError, check_endpoint

    try:
        if endpoint is not None:
            check_endpoint(endpoint, "--endpoint")
        public, secret = generate(directory, name, endpoint)
    except (SettingsError, KeyFileError) as error:
        fail(str(error))
    role = "member" if endpoint else "client"
    result = {"name": name, "role": role, "endpoint": endpoint, "public": str(public), "secret": str(secret)}
    emit(result, as_json, f"wrote {role} key {public} and {secret} (mode 0600)")
