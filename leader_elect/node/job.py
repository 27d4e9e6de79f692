"""``leader-elect run``: a command that runs only while this member holds the leader's claim.

The job follows the member's readout after every round: it starts the command when the member
claims (``is_leader``), asks it to stop (SIGTERM, then SIGKILL ``grace_s`` later) when the member
stops claiming, leaves or is told to stop, and starts it again when the claim returns. A command
that exits on its own while the member leads is started again after RESTART_S.

The command runs under the lease supervisor (``supervisor.py``), a process of its own, which kills
the command's whole process group unless the member renews the lease within ``lease_s``: so a
member that stalls loses its command without having to run, before any other member can have
taken over (docs/SAFETY.md, "Never two at once"). The member renews at every round. The command
gets ``LEADER_ELECT_MEMBER``, ``LEADER_ELECT_LEADER`` (this member's ID) and
``LEADER_ELECT_GENERATION`` (the claim's fencing token: docs/OPERATIONS.md, "Fencing") in its
environment. ``busy`` is True until the supervisor has reported the group gone: only then does the
member release its claim (``Member.work_stopped``), and only then may another member start its own.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from . import supervisor
from .children import parent_death_hook

DEFAULT_GRACE_S = 5.0
RESTART_S = 1.0
SUPERVISOR = Path(supervisor.__file__)


class LeaderJob:
    def __init__(self, command: list[str], grace_s: float, log: Callable[..., None], lease_s: float = 0.1) -> None:
        self.command = command
        self.grace_s = grace_s
        self.lease_s = lease_s
        self.log = log
        self.supervisor: subprocess.Popen | None = None
        self.pid: int | None = None  # the command's pid (its process group), as the supervisor reported it
        self.stopping = False  # a graceful stop was asked for
        self.restart_at = 0.0
        self.killed = 0  # commands that needed SIGKILL (after the grace period, or a lease that ran out)
        self.starts = 0
        self.lease_expiries = 0
        self._report: int | None = None  # our end of the supervisor's report pipe
        #: A supervisor started ahead, waiting for START (its process and our end of its report pipe): a new
        #: leader's command then waits for no interpreter to start (70-100 ms measured here).
        self._standby: tuple[subprocess.Popen, int] | None = None
        self._reported = b""
        self._ended: tuple[int, str] | None = None
        self._death_hook = parent_death_hook(signal.SIGKILL)

    @property
    def busy(self) -> bool:
        """A command may be alive: started and not yet reported gone (with its whole group)."""
        return self.supervisor is not None

    def follow(self, leading: bool, member_id: int, generation: int, now: float, renew: bool = True) -> None:
        """After every round: renew the lease (unless ``renew`` is False: a member in a minority under
        ``--expect``, whose command must be gone within its lease), start, stop or reap as the claim says."""
        if self.supervisor is not None:
            self._read_reports()
            if self._ended is not None or self.supervisor.poll() is not None:
                self._reaped(now)
        if self.supervisor is not None:
            if renew:
                self._send(supervisor.RENEW)
            if not leading and not self.stopping:
                self.stopping = True
                self._send(supervisor.TERMINATE)
                self.log(f"no longer the leader: SIGTERM to command pid {self.pid}", "job-stopping", pid=self.pid)
        elif leading and now >= self.restart_at:
            self._start(member_id, generation, now)
        elif self._standby is None or self._standby[0].poll() is not None:
            self._standby = self._spawn(now)

    def _spawn(self, now: float) -> tuple[subprocess.Popen, int] | None:
        """A supervisor on standby, or None (said in the log) if none can be started."""
        if self._standby is not None:
            self._close(*self._standby)
        read_end, write_end = os.pipe()
        try:
            process = subprocess.Popen(
                [sys.executable, "-S", str(SUPERVISOR), str(write_end), repr(self.lease_s), repr(self.grace_s), "--",
                 *self.command], stdin=subprocess.PIPE, pass_fds=(write_end,), preexec_fn=self._death_hook)
        except OSError as error:
            os.close(read_end)
            self.log(f"cannot start the supervisor of {self.command[0]!r}: {error}; trying again in {RESTART_S:g} s",
                     "job-failed", "warning")
            self.restart_at = now + RESTART_S
            return None
        finally:
            os.close(write_end)
        fcntl.fcntl(read_end, fcntl.F_SETFL, fcntl.fcntl(read_end, fcntl.F_GETFL) | os.O_NONBLOCK)
        return process, read_end

    @staticmethod
    def _close(process: subprocess.Popen, report: int) -> None:
        """A supervisor that started nothing: end of file on its stdin ends it."""
        if process.stdin is not None:
            try:
                process.stdin.close()
            except BrokenPipeError:
                pass
        try:
            process.wait(1.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        os.close(report)

    def _start(self, member_id: int, generation: int, now: float) -> None:
        if self._standby is None or self._standby[0].poll() is not None:
            self._standby = self._spawn(now)
            if self._standby is None:
                return
        (self.supervisor, read_end), self._standby = self._standby, None
        self._report, self._reported, self._ended, self.pid, self.stopping = read_end, b"", None, None, False
        self.starts += 1
        self._send(supervisor.RENEW)  # the lease counts from here
        self._send(supervisor.MEMBER, member_id)
        self._send(supervisor.START, generation)
        self.log(f"the leader (generation {generation}): starting {' '.join(self.command)!r} under supervisor "
                 f"pid {self.supervisor.pid} (lease {self.lease_s * 1000:g} ms)", "job-started",
                 supervisor=self.supervisor.pid, generation=generation)

    def _send(self, kind: bytes, value: int | None = None) -> None:
        """One record to the running supervisor; ``value`` None: our clock now (a renewal's stamp)."""
        assert self.supervisor is not None and self.supervisor.stdin is not None
        try:
            self.supervisor.stdin.write(supervisor.RECORD.pack(kind, time.monotonic_ns() if value is None else value))
            self.supervisor.stdin.flush()
        except (BrokenPipeError, ValueError):
            pass  # it is gone: the next follow reaps it

    def _read_reports(self) -> None:
        while self._report is not None:
            try:
                data = os.read(self._report, 4096)
            except BlockingIOError:
                return
            if not data:
                return
            self._reported += data
            *lines, self._reported = self._reported.split(b"\n")
            for line in lines:
                self._report_line(line.decode(errors="replace"))

    def _report_line(self, line: str) -> None:
        words = line.split(maxsplit=2)
        if words[:1] == ["started"] and len(words) == 2:
            self.pid = int(words[1])
            self.log(f"command pid {self.pid} started", "job-running", pid=self.pid)
        elif words[:1] == ["ended"] and len(words) == 3:
            self._ended = (int(words[1]), words[2])
        elif words[:1] == ["failed"]:
            self.log(f"cannot start {self.command[0]!r}: {line[7:]}; trying again in {RESTART_S:g} s",
                     "job-failed", "warning")

    def _reaped(self, now: float) -> None:
        """The supervisor reported the group gone, or died itself (then the command's parent-death signal
        killed the command, and we kill what is left of its group)."""
        assert self.supervisor is not None
        try:
            self.supervisor.wait(1.0)
        except subprocess.TimeoutExpired:  # reported, but not exited yet: it exits right after its report
            self.supervisor.kill()
            self.supervisor.wait()
        self._read_reports()
        if self._ended is None:
            if self.pid is not None:
                try:
                    os.killpg(self.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            code, reason = -signal.SIGKILL, f"supervisor-lost (exit {self.supervisor.returncode})"
        else:
            code, reason = self._ended
        if reason in ("lease", "grace"):
            self.killed += 1
        if reason == "lease":
            self.lease_expiries += 1
        ours = self.stopping or reason != "exit"
        how = f"signal {-code}" if code < 0 else f"exit {code}"
        level = "warning" if reason in ("lease", "grace") or reason.startswith("supervisor") else "info"
        self.log(f"command pid {self.pid} ended ({how}, {reason})" + ("" if ours else
                 f" on its own while leading: starting it again in {RESTART_S:g} s"), "job-ended", level,
                 pid=self.pid, returncode=code, reason=reason)
        if not ours:  # it exited on its own: not at once again (a command that fails at start would spin)
            self.restart_at = now + RESTART_S
        if self.supervisor.stdin is not None:
            try:
                self.supervisor.stdin.close()
            except BrokenPipeError:
                pass
        if self._report is not None:
            os.close(self._report)
        self.supervisor, self._report, self.pid, self.stopping = None, None, None, False

    def stop(self, renew: bool = True) -> int:
        """The member is leaving and its loop has ended: whatever is left is stopped now (SIGTERM, the grace
        period, SIGKILL), renewing the lease meanwhile (unless ``renew`` is False: ``follow``). 1 if SIGKILL
        was ever needed."""
        if self.supervisor is not None:
            if not self.stopping:
                self.stopping = True
                self._send(supervisor.TERMINATE)
            deadline = time.monotonic() + self.grace_s + self.lease_s + 1.0
            while self.supervisor.poll() is None and time.monotonic() < deadline:
                if renew:
                    self._send(supervisor.RENEW)
                time.sleep(min(0.01, self.lease_s / 4))
            self._reaped(time.monotonic())
        if self._standby is not None:
            self._close(*self._standby)
            self._standby = None
        return 1 if self.killed else 0


class NoJob:
    """A member run with ``member``, not ``run``: no command to follow its leadership."""

    busy = False
    grace_s = lease_s = 0.0

    def follow(self, leading: bool, member_id: int, generation: int, now: float, renew: bool = True) -> None:
        pass

    def stop(self, renew: bool = True) -> int:
        return 0
