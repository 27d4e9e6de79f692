"""``leader-elect run``: a command that runs only while this member is the stable leader.

The job follows the member's readout after every step: it starts the command when the
member becomes the stable leader (``is_leader``), sends it SIGTERM when the member stops
being the stable leader, leaves or is told to stop, and SIGKILL if it is still running
``grace_s`` later; it starts it again when leadership returns. A command that exits on its
own while the member leads is started again after RESTART_S. The command gets
``LEADER_ELECT_MEMBER`` (this member's ID) and ``LEADER_ELECT_LEADER`` (the leader's ID, the
same) in its environment, its own process group (so a stop reaches the whole group), and a
parent-death signal: if the member dies, even by kill -9, the kernel sends it SIGKILL, so a
command never outlives its member and no two members' commands run for longer than a grace
period. Keep ``grace_s`` below a readout window plus a failover's climb (a new leader needs at
least that long to claim), and let the command exit promptly on SIGTERM.
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Callable

from .children import parent_death_hook

DEFAULT_GRACE_S = 5.0
RESTART_S = 1.0


class LeaderJob:
    def __init__(self, command: list[str], grace_s: float, log: Callable[..., None]) -> None:
        self.command = command
        self.grace_s = grace_s
        self.log = log
        self.child: subprocess.Popen | None = None
        self.terminated_at: float | None = None  # when we sent SIGTERM to the running child
        self.restart_at = 0.0
        self.killed = 0  # children that needed SIGKILL after the grace period
        self.starts = 0
        self._death_hook = parent_death_hook(signal.SIGKILL)

    def follow(self, leading: bool, member_id: int, now: float) -> None:
        """After every step and tick: start, stop, reap or escalate as the readout says."""
        if self.child is not None and self.child.poll() is not None:
            self._reaped(now)
        if self.child is not None and self.terminated_at is not None and now - self.terminated_at >= self.grace_s:
            self._signal(signal.SIGKILL)
            self.killed += 1
            self.log(f"command pid {self.child.pid} still running {self.grace_s:g} s after SIGTERM: SIGKILL",
                     "job-killed", "warning", pid=self.child.pid)
            self.terminated_at = None  # reaped on a later call
        if leading and self.child is None and now >= self.restart_at:
            self._start(member_id, now)
        elif not leading and self.child is not None and self.terminated_at is None and self.child.poll() is None:
            self.terminated_at = now
            self._signal(signal.SIGTERM)
            self.log(f"no longer the stable leader: SIGTERM to command pid {self.child.pid}", "job-stopping",
                     pid=self.child.pid)

    def _start(self, member_id: int, now: float) -> None:
        env = {**os.environ, "LEADER_ELECT_MEMBER": str(member_id), "LEADER_ELECT_LEADER": str(member_id)}
        try:
            self.child = subprocess.Popen(self.command, env=env, stdin=subprocess.DEVNULL, start_new_session=True,
                                          preexec_fn=self._death_hook)
        except OSError as error:
            self.log(f"cannot start {self.command[0]!r}: {error}; trying again in {RESTART_S:g} s", "job-failed",
                     "warning")
            self.child = None
            self.restart_at = now + RESTART_S
            return
        self.starts += 1
        self.terminated_at = None
        self.log(f"the stable leader: started {' '.join(self.command)!r} as pid {self.child.pid}", "job-started",
                 pid=self.child.pid)

    def _reaped(self, now: float) -> None:
        assert self.child is not None
        code = self.child.returncode
        ours = self.terminated_at is not None or code in (-signal.SIGTERM, -signal.SIGKILL)
        how = f"signal {-code}" if code < 0 else f"exit {code}"
        self.log(f"command pid {self.child.pid} ended ({how})" + ("" if ours else
                 f" on its own while leading: starting it again in {RESTART_S:g} s"), "job-ended",
                 pid=self.child.pid, returncode=code)
        if not ours:
            self.restart_at = now + RESTART_S
        self.child = None
        self.terminated_at = None

    def _signal(self, signum: int) -> None:
        assert self.child is not None
        try:
            os.killpg(self.child.pid, signum)  # its own group: what it started goes too
        except ProcessLookupError:
            pass

    def stop(self) -> int:
        """The member is leaving: SIGTERM, wait up to the grace period, SIGKILL. 1 if SIGKILL was needed."""
        if self.child is not None and self.child.poll() is None:
            self._signal(signal.SIGTERM)
            self.log(f"leaving: SIGTERM to command pid {self.child.pid}", "job-stopping", pid=self.child.pid)
            try:
                self.child.wait(self.grace_s)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL)
                self.child.wait(self.grace_s)
                self.killed += 1
        if self.child is not None:
            self._reaped(0.0)
        return 1 if self.killed else 0


class NoJob:
    """A member run with ``member``, not ``run``: no command to follow its leadership."""

    def follow(self, leading: bool, member_id: int, now: float) -> None:
        pass

    def stop(self) -> int:
        return 0
