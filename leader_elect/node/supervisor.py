"""The lease supervisor of `leader-elect run`: a small process between the member and its command.

Why a process of its own: a member whose event loop stalls (SIGSTOP, a long pause, swapping, CPU
throttling) cannot stop its command, and the next leader may already be starting one. This process
does not need the member to run: it kills the command's whole process group unless the member
renews the lease in time (docs/SAFETY.md, "Never two at once").

It is run as a script (``python -S supervisor.py``) and imports only the standard library, so it
starts in a few milliseconds and shares nothing with the member but two pipes:

- stdin, from the member: records of RECORD (a kind and the member's CLOCK_MONOTONIC in
  nanoseconds): ``R`` renews the lease until that time plus the lease; ``T`` asks for a graceful stop
  (SIGTERM to the group, SIGKILL ``grace`` seconds later). End of file (the member is gone, however
  it died) kills the group at once.
- the report descriptor, to the member: one line ``started PID``, then one line
  ``ended RETURNCODE REASON`` once the command's group has been killed or the command has exited and
  the group has been cleared (REASON: exit, stopped, grace, lease, member-gone).

The lease counts from the member's clock reading in the renewal, not from when this process read
it, so a renewal that waited in the pipe while this process was starved extends nothing. The
command runs in its own session (process group) with a parent-death SIGKILL, so it also dies if
this process is killed; the supervisor is a child subreaper, so what the command started and left
behind in its group is reaped here too. A process that leaves the command's group (setsid) is not
covered.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import struct
import subprocess
import sys
import time

RECORD = struct.Struct("<cq")
RENEW = b"R"
TERMINATE = b"T"
PR_SET_PDEATHSIG = 1
PR_SET_CHILD_SUBREAPER = 36
USAGE = "usage: supervisor.py REPORT_FD LEASE_S GRACE_S -- COMMAND [ARGS...]"


def _prctl() -> ctypes._CFuncPtr | None:  # type: ignore[name-defined]
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def _killpg(pgid: int, signum: int) -> None:
    try:
        os.killpg(pgid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def supervise(report_fd: int, lease_s: float, grace_s: float, command: list[str]) -> int:
    prctl = _prctl()
    if prctl is not None:
        prctl(PR_SET_CHILD_SUBREAPER, 1)

    def death_signal() -> None:  # pragma: no cover - in the child between fork and exec
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # ignored signals survive exec: not the command's
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))

    report = os.fdopen(report_fd, "w", buffering=1)
    lease_ns, deadline = int(lease_s * 1e9), time.monotonic_ns() + int(lease_s * 1e9)
    try:
        child = subprocess.Popen(command, stdin=subprocess.DEVNULL, start_new_session=True,
                                 preexec_fn=death_signal)
    except OSError as error:
        report.write(f"failed {error}\n")
        return 127
    report.write(f"started {child.pid}\n")
    exited = select.poll()
    pidfd = os.pidfd_open(child.pid) if hasattr(os, "pidfd_open") else None
    if pidfd is not None:
        exited.register(pidfd, select.POLLIN)
    exited.register(0, select.POLLIN)
    pending = b""
    kill_at: int | None = None  # after a graceful stop was asked for: when SIGKILL follows
    reason = "exit"
    while True:
        now = time.monotonic_ns()
        due = deadline if kill_at is None else min(deadline, kill_at)
        if now >= due:
            reason = "lease" if now >= deadline else "grace"
            break
        wait_ms = (due - now) / 1e6 if pidfd is not None else min(10.0, (due - now) / 1e6)
        ready = dict(exited.poll(max(1, int(wait_ms + 1))))
        if child.poll() is not None:
            reason = "exit" if kill_at is None else "stopped"
            break
        if ready.get(0):
            data = os.read(0, 4096)
            if not data:
                reason = "member-gone"
                break
            pending += data
            whole = len(pending) - len(pending) % RECORD.size
            for at in range(0, whole, RECORD.size):
                kind, stamp = RECORD.unpack_from(pending, at)
                if kind == RENEW:
                    deadline = max(deadline, stamp + lease_ns)
                elif kind == TERMINATE and kill_at is None:
                    _killpg(child.pid, signal.SIGTERM)
                    kill_at = time.monotonic_ns() + int(grace_s * 1e9)
            pending = pending[whole:]
    _killpg(child.pid, signal.SIGKILL)  # the whole group, also what the command left behind
    code = child.wait()
    _reap_orphans()
    report.write(f"ended {code} {reason}\n")
    report.close()
    return 0


def _reap_orphans() -> None:
    """Children of the command that were reparented to us (we are a subreaper) and have died."""
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return


def main(argv: list[str]) -> int:
    if len(argv) < 5 or argv[3] != "--":
        print(USAGE, file=sys.stderr)
        return 2
    try:
        report_fd, lease_s, grace_s = int(argv[0]), float(argv[1]), float(argv[2])
    except ValueError:
        print(USAGE, file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # only the member stops us: a stray SIGTERM to our group
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (Ctrl-C in the member's terminal) must not orphan the lease
    return supervise(report_fd, lease_s, grace_s, argv[4:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
