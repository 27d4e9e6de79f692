"""Counting the live commands of `leader-elect run` members from their own pid files (tests only).

Each command is a small Python process (``CHILD``) that writes ``PID-MEMBER-GENERATION.pid`` while it
lives; a file whose process is gone does not count, so a command killed with SIGKILL stops counting
the moment it dies. ``Children`` samples them every few milliseconds and fails at the first sample
with two.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

#: The command: a pid file while it lives; on SIGTERM it takes ``argv[2]`` seconds (0: none) to stop.
CHILD = r"""
import os, signal, sys, time
path = os.path.join(sys.argv[1], f"{os.getpid()}-{os.environ['LEADER_ELECT_MEMBER']}-"
                                 f"{os.environ.get('LEADER_ELECT_GENERATION', '0')}.pid")
slow = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
open(path, "w").close()
def stop(*_):
    time.sleep(slow)
    os.unlink(path)
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
while True:
    time.sleep(1)
"""


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


class Children:
    """Live commands, from their pid files, and the longest time two of them lived at once (never > 0)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.most = 0
        self.timeline: list[tuple[float, list[int]]] = []
        self.started = time.monotonic()
        self.generations: list[tuple[int, int]] = []  # (member, generation) of each command, in start order

    def live(self) -> list[tuple[int, int]]:
        result = []
        for path in self.directory.glob("*.pid"):
            try:
                pid, member, generation = (int(part) for part in path.stem.split("-"))
            except ValueError:
                continue
            if alive(pid):
                result.append((pid, member))
                if (member, generation) not in self.generations:
                    self.generations.append((member, generation))
        owners = sorted(member for _, member in result)
        if not self.timeline or self.timeline[-1][1] != owners:
            self.timeline.append((round(time.monotonic() - self.started, 3), owners))
        self.most = max(self.most, len(result))
        assert len(result) <= 1, f"two commands at once: {result} ({self.timeline})"
        return result

    def watch(self, seconds: float) -> None:
        """Sample for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.live()
            time.sleep(0.005)

    def wait_for(self, member_id: int, timeout: float = 90.0) -> int:
        """Until exactly one command runs, and it is ``member_id``'s (its pid); never two meanwhile."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            live = self.live()
            if [member for _, member in live] == [member_id]:
                return live[0][0]
            time.sleep(0.005)
        raise AssertionError(f"no single command of member {member_id} within {timeout} s: {self.timeline}")

    def gaps(self) -> list[float]:
        """Seconds without any command between one command and the next (the handover gaps)."""
        result, ended = [], None
        for at, owners in self.timeline:
            if not owners and ended is None:
                ended = at
            elif owners and ended is not None:
                result.append(round(at - ended, 3))
                ended = None
        return result
