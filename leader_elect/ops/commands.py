"""Counting the live commands of `leader-elect run` members from their own pid files (tests, benchmarks).

Each command is a small Python process (``CHILD``) that writes ``PID-MEMBER-GENERATION.pid`` while it
lives; a file whose process is gone does not count, so a command killed with SIGKILL stops counting
the moment it dies. ``Children`` samples them every few milliseconds and fails at the first sample
with two.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any, Protocol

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
    """Running and not a zombie. A process reaped between the open and the read of its stat file gives ESRCH."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


class Children:
    """Live commands, from their pid files, and the longest time two of them lived at once (never > 0)."""

    def __init__(self, directory: Path, strict: bool = True) -> None:
        """``strict``: fail at the first sample with two (tests); else measure (``overlap_s``: benchmarks)."""
        self.directory = directory
        self.strict = strict
        self.overlap_s = 0.0  # the longest stretch of samples with two or more live commands
        self._two_since: float | None = None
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
        now = time.monotonic()
        if not self.timeline or self.timeline[-1][1] != owners:
            self.timeline.append((round(now - self.started, 3), owners))
        self.most = max(self.most, len(result))
        if len(result) > 1:
            assert not self.strict, f"two commands at once: {result} ({self.timeline})"
            self._two_since = now if self._two_since is None else self._two_since
        elif self._two_since is not None:  # the stretch ends at the first sample that shows it ended
            self.overlap_s = max(self.overlap_s, round(now - self._two_since, 3))
            self._two_since = None
        return result

    def by_member(self, key_of: dict[int, Any]) -> dict[Any, int]:
        """Live commands counted by member, keyed by ``key_of[its ID]`` (a pid file names its member's ID)."""
        counts: dict[Any, int] = {}
        for _, member_id in self.live():
            counts[key_of[member_id]] = counts.get(key_of[member_id], 0) + 1
        return counts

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


#: A command that writes to one SQLite database through a compare-and-set on its fencing token
#: (docs/OPERATIONS.md, "Fencing"), every 20 ms, and keeps a pid file as ``CHILD`` does. ``argv``: the
#: database, the pid directory. A write refused (a newer generation has written) is logged in ``refused``.
FENCED_WRITER = r"""
import os, signal, sqlite3, sys, time
database, directory = sys.argv[1], sys.argv[2]
member, generation = int(os.environ["LEADER_ELECT_MEMBER"]), int(os.environ["LEADER_ELECT_GENERATION"])
path = os.path.join(directory, f"{os.getpid()}-{member}-{generation}.pid")
open(path, "w").close()
def stop(*_):
    os.unlink(path)
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
store = sqlite3.connect(database, timeout=30, isolation_level=None)
while True:
    store.execute("BEGIN IMMEDIATE")
    if store.execute("UPDATE fence SET generation = ? WHERE id = 1 AND generation <= ?",
                     (generation, generation)).rowcount:
        store.execute("INSERT INTO writes (generation, member) VALUES (?, ?)", (generation, member))
    else:
        store.execute("INSERT INTO refused (generation, member) VALUES (?, ?)", (generation, member))
    store.execute("COMMIT")
    time.sleep(0.02)
"""


def fenced_store(database: Path) -> None:
    """The database ``FENCED_WRITER`` writes to, empty."""
    import sqlite3

    with sqlite3.connect(database) as store:
        store.executescript("""
            CREATE TABLE fence (id INTEGER PRIMARY KEY CHECK (id = 1), generation INTEGER NOT NULL);
            INSERT INTO fence VALUES (1, 0);
            CREATE TABLE writes (row INTEGER PRIMARY KEY, generation INTEGER NOT NULL, member INTEGER NOT NULL);
            CREATE TABLE refused (row INTEGER PRIMARY KEY, generation INTEGER NOT NULL, member INTEGER NOT NULL);
        """)


def run_settings(pids: Path, command: str = CHILD, *args: str, grace_s: float = 2.0) -> dict[str, Any]:
    """LocalCluster settings of `run` members whose command is the Python script ``command`` (``CHILD``: its
    ``args`` after the pid directory; ``FENCED_WRITER``: the database first), with JSON logs to read events
    from and no recording."""
    arguments = [str(pids), *args] if command == CHILD else [*args, str(pids)]
    return {"tick_ms": 10, "log_format": '"json"', "__no_record__": True, "__grace_s__": grace_s,
            "__run__": [sys.executable, "-c", command, *arguments]}


class _Adds(Protocol):
    def add(self, member_id: int, peers: list[Any] = ...) -> Any: ...


def line(cluster: _Adds, ids: list[int]) -> list[Any]:
    """Members added on a line, in the order given (each seeded with the one before)."""
    members: list[Any] = []
    for member_id in ids:
        members.append(cluster.add(member_id, members[-1:]))
    return members
