"""`keys generate`: CurveZMQ key files (docs/SECURITY.md)."""

from __future__ import annotations

from pathlib import Path

from .common import emit, fail


def generate(directory: Path, name: str, endpoint: str | None, as_json: bool) -> None:
    from ..node.keys import KeyFileError
    from ..node.keys import generate as write_pair
    from ..node.settings import SettingsError, check_endpoint

    try:
        if endpoint is not None:
            check_endpoint(endpoint, "--endpoint")
        public, secret = write_pair(directory, name, endpoint)
    except (SettingsError, KeyFileError) as error:
        fail(str(error))
    role = "member" if endpoint else "client"
    result = {"name": name, "role": role, "endpoint": endpoint, "public": str(public), "secret": str(secret)}
    emit(result, as_json, f"wrote {role} key {public} and {secret} (mode 0600)")
