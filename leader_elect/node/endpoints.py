"""Endpoint checks, light enough for every control command to import (no numpy, no member config)."""

from __future__ import annotations

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from typing import Any


MAX_ENDPOINT_BYTES = 255  # well inside the protocol's 256 characters (docs/PROTOCOL.md)


class SettingsError(ValueError):
    """A setting that the daemon or a command refuses."""


def host_port(endpoint: str) -> tuple[str, int]:
    """A checked endpoint's host (an IPv6 address without its brackets) and port, to dial it."""
    host, _, port = endpoint[len("tcp://"):].rpartition(":")
    return host.removeprefix("[").removesuffix("]"), int(port)


def check_endpoint(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value.startswith("tcp://") or ":" not in value[6:] or \
            len(value.encode()) > MAX_ENDPOINT_BYTES:
        raise SettingsError(f"{what} must look like tcp://HOST:PORT, got {value!r}")
    host, _, port = value[6:].rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SettingsError(f"{what} must look like tcp://HOST:PORT with a port in 1..65535, got {value!r}")
    return value


def parse_id(value: Any) -> int:
    """IDs are integers >= 1; '3' from a command line is fine, '3.5', '0', 'x' are not."""
    if isinstance(value, str):
        text = value.strip()
        if not text.lstrip("+").isdigit():
            raise SettingsError(f"member id must be an integer >= 1, got {value!r}")
        value = int(text)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SettingsError(f"member id must be an integer >= 1, got {value!r}")
    return value
