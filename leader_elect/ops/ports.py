"""Free TCP ports for local members, chosen so that nothing else is likely to take them.

A port is chosen before the member that binds it starts, so there is a window in which
another socket can take it. Asking the OS for port 0 is the usual trick, but it hands out
ports from the ephemeral range, the same range the kernel uses for the source port of every
outgoing connection; a busy machine (members dialling each other, a parallel test run) can
take the port in that window. So ports come from below the ephemeral range, at random, are
checked by binding them, and are never handed out twice by one process: a test that
restarts a member on its old port does so on purpose, not by accident. Several processes that pick
ports at once (a parallel test run's workers) are given disjoint ranges in ``LEADER_ELECT_PORTS``
(``LOW-HIGH``), so that none takes a port another has handed out.
"""

from __future__ import annotations

import os
import random
import socket
from pathlib import Path

EPHEMERAL_RANGE_FILE = Path("/proc/sys/net/ipv4/ip_local_port_range")
FALLBACK_EPHEMERAL_LOW = 49152  # IANA's dynamic range, where /proc does not say
LOWEST_PORT = 20000  # above the registered services that are commonly running
ATTEMPTS = 200
PORTS_ENV = "LEADER_ELECT_PORTS"

_handed_out: set[int] = set()
_chooser = random.SystemRandom()


def ephemeral_low() -> int:
    """The lowest port the kernel may pick as a source port for outgoing connections."""
    try:
        return int(EPHEMERAL_RANGE_FILE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return FALLBACK_EPHEMERAL_LOW


def _bindable(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((host, port))
        except OSError:
            return False
    return True


def port_range() -> tuple[int, int]:
    """Where ports are chosen: ``LEADER_ELECT_PORTS`` (``LOW-HIGH``) if set, else from LOWEST_PORT to just
    below the ephemeral range."""
    given = os.environ.get(PORTS_ENV)
    if given:
        try:
            low, high = (int(part) for part in given.split("-"))
        except ValueError:
            raise ValueError(f"{PORTS_ENV} must be LOW-HIGH (two port numbers), got {given!r}") from None
        if not 1 <= low <= high <= 65535:
            raise ValueError(f"{PORTS_ENV} must be LOW-HIGH with 1 <= LOW <= HIGH <= 65535, got {given!r}")
        return low, high
    return LOWEST_PORT, ephemeral_low() - 1


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free right now on ``host``, in ``port_range()`` (outside the ephemeral range), new to this
    process."""
    low, high = port_range()
    if high - low >= 1000 or os.environ.get(PORTS_ENV):
        for _ in range(ATTEMPTS):
            port = _chooser.randint(low, high)
            if port not in _handed_out and _bindable(host, port):
                _handed_out.add(port)
                return port
    # No room below the ephemeral range (an unusual kernel setting): let the OS choose.
    for _ in range(ATTEMPTS):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.bind((host, 0))
            port = int(probe.getsockname()[1])
        if port not in _handed_out:
            _handed_out.add(port)
            return port
    raise OSError(f"no free TCP port found on {host} in {ATTEMPTS} attempts")
