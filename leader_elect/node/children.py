"""Child processes that must not outlive us: the kernel's parent-death signal (Linux)."""

from __future__ import annotations

import ctypes
import signal
import sys
from collections.abc import Callable

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def parent_death_hook(signum: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A preexec_fn that asks for ``signum`` (SIGTERM: a member's graceful leave) when the parent dies,
    however it dies.

    libc is looked up here, in the parent: the child, forked from a process with ZeroMQ's
    threads, only makes the one call. None off Linux.
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None

    def hook() -> None:  # pragma: no cover - runs in the child between fork and exec
        prctl(PR_SET_PDEATHSIG, int(signum))

    return hook
