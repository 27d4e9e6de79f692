"""The lease supervisor of `leader-elect run`: a small process between the member and its command.

Why a process of its own: a member whose event loop stalls (SIGSTOP, a long pause, swapping, CPU
throttling) cannot stop its command, and the next leader may already be starting one. This process
does not need the member to run: it kills the command's whole process group unless the member
renews the lease in time (docs/SAFETY.md, "Never two at once").

It is run as a script (``python -S supervisor.py``) and imports only the standard library, so it
starts in a few milliseconds and shares nothing with the member but two pipes:

- stdin, from the member: records of RECORD (a kind and a number). ``R`` (the member's
  CLOCK_MONOTONIC in nanoseconds) renews the lease until that time plus the lease; ``M`` (an ID)
  is the member's ID for the command's environment; ``S`` (a generation) starts the command: until
  then the supervisor waits on standby, started ahead so that a new leader's command need not wait
  for an interpreter to start; ``T`` asks for a graceful stop (SIGTERM to the group, SIGKILL
  ``grace`` seconds later). End of file (the member is gone, however it died) kills the group at once.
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
MEMBER = b"M"
START = b"S"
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


class Supervisor:
    """One command's life: on standby until START, then under the lease until its group is gone."""

    def __init__(self, report_fd: int, lease_s: float, grace_s: float, command: list[str]) -> None:
        self.report = os.fdopen(report_fd, "w", buffering=1)
        self.lease_ns, self.grace_ns = int(lease_s * 1e9), int(grace_s * 1e9)
        self.command = command
        self.prctl = _prctl()
        if self.prctl is not None:
            self.prctl(PR_SET_CHILD_SUBREAPER, 1)
        self.child: subprocess.Popen | None = None
        self.member_id = os.environ.get("LEADER_ELECT_MEMBER", "")
        self.renewed: int | None = None  # the member's clock at its latest renewal
        self.deadline = 0
        self.kill_at: int | None = None  # after a graceful stop was asked for: when SIGKILL follows
        self.poller = select.poll()
        self.poller.register(0, select.POLLIN)
        self.pending = b""

    def run(self) -> int:
        reason = self._serve()
        if self.child is None:
            return 0  # the member went away before it started anything
        _killpg(self.child.pid, signal.SIGKILL)  # the whole group, also what the command left behind
        code = self.child.wait()
        _reap_orphans()
        self.report.write(f"ended {code} {reason}\n")
        self.report.close()
        return 0

    def _serve(self) -> str:
        """Until the command's group must go (or has gone): the reason."""
        while True:
            if self.child is not None:
                now = time.monotonic_ns()
                due = self.deadline if self.kill_at is None else min(self.deadline, self.kill_at)
                if now >= due:
                    return "lease" if now >= self.deadline else "grace"
                timeout = max(1, int((due - now) / 1e6 + 1))
            else:
                timeout = -1  # on standby: nothing to watch but the member
            ready = dict(self.poller.poll(timeout))
            if self.child is not None and self.child.poll() is not None:
                return "exit" if self.kill_at is None else "stopped"
            if ready.get(0):
                data = os.read(0, 4096)
                if not data:
                    return "member-gone"
                if not self._take(data):
                    return "failed"

    def _take(self, data: bytes) -> bool:
        self.pending += data
        whole = len(self.pending) - len(self.pending) % RECORD.size
        for at in range(0, whole, RECORD.size):
            kind, value = RECORD.unpack_from(self.pending, at)
            if kind == RENEW:
                self.renewed = value
                self.deadline = max(self.deadline, value + self.lease_ns)
            elif kind == MEMBER:
                self.member_id = str(value)
            elif kind == START and self.child is None:
                if not self._start(value):
                    return False
            elif kind == TERMINATE and self.child is not None and self.kill_at is None:
                _killpg(self.child.pid, signal.SIGTERM)
                self.kill_at = time.monotonic_ns() + self.grace_ns
        self.pending = self.pending[whole:]
        return True

    def _start(self, generation: int) -> bool:
        prctl = self.prctl

        def death_signal() -> None:  # pragma: no cover - in the child between fork and exec
            signal.signal(signal.SIGTERM, signal.SIG_DFL)  # ignored signals survive exec: not the command's
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            if prctl is not None:
                prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))

        # The lease counts from the renewal the member sent just before START, not from now.
        self.deadline = (self.renewed if self.renewed is not None else time.monotonic_ns()) + self.lease_ns
        env = {**os.environ, "LEADER_ELECT_MEMBER": self.member_id, "LEADER_ELECT_LEADER": self.member_id,
               "LEADER_ELECT_GENERATION": str(generation)}
        try:
            self.child = subprocess.Popen(self.command, stdin=subprocess.DEVNULL, start_new_session=True, env=env,
                                          preexec_fn=death_signal)
        except OSError as error:
            self.report.write(f"failed {error}\n")
            self.report.close()
            return False
        self.report.write(f"started {self.child.pid}\n")
        return True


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
    return Supervisor(report_fd, lease_s, grace_s, argv[4:]).run()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
