"""Member daemons as child processes: the one way this project writes a member's config, starts
it, and stops it, used by the cluster launcher (``leader-elect cluster``), the tests and the
benchmarks (``ops.local``).

A member's config file is the format of services/member.example.toml: a ``[member]`` table
of TOML values. Every process is stopped by its own PID; ``stop_all`` signals every member
first and then waits, so stopping N members takes one timeout, not N.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

from ..node.children import parent_death_hook

STOP_TIMEOUT_S = 5.0


def member_command(config: Path, name: str, run_id: str, log_dir: Path, record: bool = True,
                   launcher: list[str] | None = None, leader_command: list[str] | None = None,
                   grace_s: float = 5.0, lease_ms: float | None = None) -> list[str]:
    """The command line of one member daemon (``launcher`` replaces ``python -m leader_elect``); with
    ``leader_command``, a ``leader-elect run`` member that runs it while it leads."""
    base = launcher or [sys.executable, "-m", "leader_elect"]
    options = ["--config", str(config), "--name", name, "--run-id", run_id, "--log-dir", str(log_dir)] + \
        ([] if record else ["--no-record"])
    if leader_command is None:
        return [*base, "member", *options]
    lease = [] if lease_ms is None else ["--lease-ms", str(lease_ms)]
    return [*base, "run", "--grace-s", str(grace_s), *lease, *options, "--", *leader_command]


def write_member_config(path: Path, values: Mapping[str, str]) -> None:
    """``values``: config key -> its value already written as TOML (for example '"tcp://..."' or '0.9')."""
    path.write_text("[member]\n" + "".join(f"{key} = {value}\n" for key, value in values.items()))


def toml_value(value: object) -> str:
    """A Python str, int, float, bool or list of str as a TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def spawn(command: list[str], log: Path, env: Mapping[str, str] | None = None, own_session: bool = False,
          die_with_parent: bool = False) -> subprocess.Popen:
    """Start a member; its stdout and stderr go to ``log`` (appended)."""
    with open(log, "ab") as handle:
        return subprocess.Popen(command, stdout=handle, stderr=handle, stdin=subprocess.DEVNULL,
                                env=dict(env) if env is not None else None, start_new_session=own_session,
                                preexec_fn=parent_death_hook() if die_with_parent else None)


def stop_all(processes: Iterable[subprocess.Popen], graceful: bool = True,
             timeout_s: float = STOP_TIMEOUT_S) -> None:
    """SIGTERM (a graceful leave) or SIGKILL to every process at once, then SIGKILL to any still running."""
    processes = list(processes)
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM if graceful else signal.SIGKILL)
    deadline = time.monotonic() + timeout_s
    for process in processes:
        try:
            process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout_s)
