"""Real member processes on 127.0.0.1 for tests and benchmarks, started and stopped by ``processes``.

Ports are picked free (``ports``); every process is stopped by its own PID when the
``LocalCluster`` context ends, whatever happened inside it. Waiting is on conditions
with generous deadlines, never on fixed sleeps.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from ..core.safety import one_stable_leader
from ..node import client
from .ports import free_port
from .processes import member_command, spawn, stop_all, toml_value, write_member_config

T = TypeVar("T")
OPERATOR_KEY = "ops"

#: Lines of each member's log shown when a LocalCluster's block fails (``__exit__``).
LOG_TAIL_LINES = 40

FAST_SETTINGS = {
    "tick_ms": 10,
    "h": '{ kind = "constant", amplitude = 5e-3 }',
    "staleness_ticks": 25,
    "window": 40,
}


def wait_until(condition: Callable[[], T], timeout: float = 60.0, interval: float = 0.05, what: str = "") -> T:
    """Poll ``condition`` until it returns a truthy value; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    last: Any = None
    while time.monotonic() < deadline:
        try:
            value = condition()
        except client.Unreachable as error:
            last = error  # a member still starting or just stopped: keep waiting
        else:
            if value:
                return value
            last = value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what or condition}: last {last!r}")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, from /proc (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class LocalMember:
    member_id: int
    port: int
    peers: list[str]
    workdir: Path
    settings: dict[str, Any]
    process: subprocess.Popen | None = None
    keys: Path | None = None  # the member's CURVE key directory, also holding the operators' "ops" key
    _client_keys: Any = field(default=None, repr=False)
    host: str = "127.0.0.1"  # another address only inside a test's own network namespace (netns_lab.py)
    #: Answered since its last start (``saw``): a process takes 0.4-0.7 s to come up, and until then it
    #: has no sockets, so no other member can know of it (the benchmarks' safety ledgers wait for it).
    up: bool = False
    #: The kept connection ``view_or_none`` asks on (``client.Session``): a benchmark sweeping every member
    #: every 10 ms over a new connection each time made about 1600 handshakes a second beside the members.
    _session: Any = field(default=None, repr=False)

    @property
    def endpoint(self) -> str:
        return f"tcp://{self.host}:{self.port}"

    def start(self) -> None:
        config = self.workdir / f"member-{self.port}.toml"
        values = {"id": str(self.member_id), "bind": toml_value(self.endpoint), "peers": toml_value(self.peers)}
        values.update((key, str(value)) for key, value in self.settings.items() if not key.startswith("__"))
        if self.keys is not None:
            values["keys"] = toml_value(str(self.keys))
        write_member_config(config, values)
        # "__launcher__" replaces "python -m leader_elect" (a wrapper such as clock_jump_member.py, or
        # `ip netns exec`); "__env__" adds environment variables; "__no_record__" turns recording off;
        # "__log_dir__" records somewhere else than the work directory; "__run__" (a command) and
        # "__grace_s__" and "__lease_ms__" make it a `leader-elect run` member.
        log_dir = Path(self.settings.get("__log_dir__", self.workdir))  # where it records
        command = member_command(config, f"m{self.port}", "run", log_dir,
                                 record=not self.settings.get("__no_record__"),
                                 launcher=self.settings.get("__launcher__"),
                                 leader_command=self.settings.get("__run__"),
                                 grace_s=self.settings.get("__grace_s__", 5.0),
                                 lease_ms=self.settings.get("__lease_ms__"))
        env = {**os.environ, **self.settings.get("__env__", {})}
        self.process = spawn(command, self.workdir / f"member-{self.port}.log", env)
        self.up = False

    def saw(self, view: dict | None) -> None:
        """Note an answer (None: none came): the member is up once it has answered."""
        self.up = self.up or view is not None

    def view_or_none(self) -> dict | None:
        """Its leader view, or None if it does not answer within a second (noted with ``saw``); asked on a kept
        connection (``_session``), redialled after a restart."""
        from leader_elect.core.wire import LeaderRequest

        if self._session is None:
            self._session = client.Session(self.endpoint, self.client_keys())
        try:
            view: dict | None = self._session.request(LeaderRequest(), 1.0).data
        except client.Unreachable:
            view = None
        self.saw(view)
        return view

    def close_session(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def signal(self, signum: int, timeout: float = 10.0) -> int:
        assert self.process is not None
        self.process.send_signal(signum)
        code = self.process.wait(timeout)
        self.process = None
        return code

    def view(self) -> dict:
        return client.leader(self.endpoint, 1.0, self.client_keys())

    def log_records(self) -> list[dict[str, Any]]:
        """Its log's records, in order, of a member run with ``log_format = "json"`` (other lines skipped)."""
        path = self.workdir / f"member-{self.port}.log"
        return [json.loads(text) for text in path.read_text().splitlines() if text.startswith("{")]

    def status(self, timeout: float = 2.0) -> dict:
        from leader_elect.core.protocol import StatusRequest

        return client.request(self.endpoint, StatusRequest(), timeout, self.client_keys()).data

    def client_keys(self) -> Any:
        """The operators' key for a member run with keys (None without); read once, tests poll often."""
        if self.keys is None:
            return None
        if self._client_keys is None:
            from leader_elect.node.keys import keys_for_client

            self._client_keys = keys_for_client(self.keys, self.endpoint, OPERATOR_KEY)
        return self._client_keys


def wait_steady(member: LocalMember, timeout: float = 60.0) -> None:
    """Until the member's estimate moves by less than 1e-12 over 0.3 s (its fixed point)."""
    def steady() -> bool:
        first = member.view()["estimate"]
        time.sleep(0.3)
        return abs(member.view()["estimate"] - first) < 1e-12

    wait_until(steady, timeout, what="a steady estimate")


def send_and_count(member: LocalMember, messages: list[list[bytes]], timeout: float = 60.0) -> tuple[dict, dict]:
    """Send raw multipart messages to a member; return its status before and once all are counted as rejects."""
    import zmq

    before = member.status()
    expected = before["counters"]["rejects_total"] + len(messages)

    def counted() -> dict | None:
        status = member.status(5.0)
        return status if status["counters"]["rejects_total"] >= expected else None

    sender = zmq.Context.instance().socket(zmq.DEALER)
    sender.setsockopt(zmq.LINGER, 0)
    sender.setsockopt(zmq.SNDHWM, 0)  # queue everything here; the member drains it at its own pace
    sender.connect(member.endpoint)
    try:
        for frames in messages:
            sender.send_multipart(frames)
        # Keep the socket open until the member has read everything: closing it earlier would
        # drop whatever a slow (loaded) member had not read yet.
        return before, wait_until(counted, timeout, what="every message to be counted")
    finally:
        sender.close()


class WatchProcess:
    """A real ``leader-elect watch --json`` process whose output lines are read with deadlines."""

    def __init__(self, endpoint: str, options: tuple[str, ...]) -> None:
        self.process = subprocess.Popen([sys.executable, "-m", "leader_elect", "watch", "--connect", endpoint,
                                         "--json", *options], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self._buffer = b""
        self.subscribed: dict[str, Any] | None = None  # the subscription's answer (``watching``)

    def next_record(self, timeout: float = 60.0) -> dict[str, Any] | None:
        """The next JSON line, or None once the process has exited and its output is read."""
        deadline = time.monotonic() + timeout
        stdout = self.process.stdout
        assert stdout is not None
        while b"\n" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"no line from watch within {timeout} s (got {self._buffer!r})")
            ready, _, _ = select.select([stdout], [], [], min(remaining, 0.5))
            if ready:
                chunk = os.read(stdout.fileno(), 65536)
                if not chunk:
                    return None
                self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return json.loads(line)


@contextmanager
def watching(endpoint: str, *options: str, timeout: float = 60.0) -> Iterator[WatchProcess]:
    """A watch process, already subscribed when the block starts; stopped by its PID at the end.

    The first line (the subscription's answer) has been read, so a change made inside the
    block is one the watcher must see.
    """
    watcher = WatchProcess(endpoint, options)
    try:
        first = watcher.next_record(timeout)
        if first is None or first["kind"] != "watching":
            watcher.process.wait(timeout=30)
            raise AssertionError(f"watch answered {first!r}, exit {watcher.process.returncode}: "
                                 f"{watcher.process.stderr.read()!r}")  # type: ignore[union-attr]
        watcher.subscribed = first
        yield watcher
    finally:
        if watcher.process.poll() is None:
            watcher.process.kill()
        watcher.process.communicate(timeout=30)


def views_at_once(members: list[LocalMember], pool: ThreadPoolExecutor) -> dict[int, dict | None]:
    """Every member's view by port (None: no answer), all asked at once: when members answered at their next
    tick, 16 asked one after the other took a tick each and the sweep added about 0.1 s to what a benchmark
    measured, and asked at once a sweep still takes only the slowest answer; ``pool`` needs a worker per member."""
    return dict(zip((m.port for m in members), pool.map(LocalMember.view_or_none, members), strict=True))


@dataclass
class LocalCluster:
    workdir: Path
    settings: dict[str, Any] = field(default_factory=lambda: dict(FAST_SETTINGS))
    members: list[LocalMember] = field(default_factory=list)
    keys: Path | None = None  # with a directory, every member gets a CURVE member key there

    def add(self, member_id: int, peers: list[LocalMember] = (), start: bool = True,  # type: ignore[assignment]
            extra: dict[str, Any] | None = None, keys: Path | None = None) -> LocalMember:
        """Start a member; ``keys`` overrides the cluster's key directory for this one member."""
        settings = {**self.settings, **(extra or {})}
        member = LocalMember(member_id, free_port(), [p.endpoint for p in peers], self.workdir, settings,
                             keys=keys or self.keys)
        if member.keys is not None:
            from leader_elect.node.keys import generate

            if not (member.keys / f"{OPERATOR_KEY}.key").exists():
                generate(member.keys, OPERATOR_KEY)
            generate(member.keys, f"m{member.port}", member.endpoint)
        self.members.append(member)
        if start:
            member.start()
        return member

    def ring(self, ids: list[int]) -> list[LocalMember]:
        """Members linked in a ring (each names the previous one; the first names the last)."""
        created: list[LocalMember] = []
        for member_id in ids:
            created.append(self.add(member_id, created[-1:], start=False))
        created[0].peers.append(created[-1].endpoint)
        for member in created:
            member.start()
        return created

    def alive(self) -> list[LocalMember]:
        return [m for m in self.members if m.alive]

    def views(self) -> dict[int, dict]:
        return {m.port: m.view() for m in self.alive()}

    def agreed_leader(self) -> int | None:
        """The leader every live member names as stable, if exactly one of them claims it."""
        views = list(self.views().values())
        return views[0]["leader"] if one_stable_leader(views) else None

    def wait_for_leader(self, expected: int, timeout: float = 60.0) -> None:
        wait_until(lambda: self.agreed_leader() == expected, timeout, what=f"all members to agree on {expected}")

    def __enter__(self) -> LocalCluster:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        stop_all([m.process for m in self.members if m.process is not None], graceful=False)
        for member in self.members:
            member.close_session()
        if kind is not None and kind is not KeyboardInterrupt:  # a failed test or benchmark: show what they said
            for member in self.members:
                log = self.workdir / f"member-{member.port}.log"
                lines = log.read_text(errors="replace").splitlines()[-LOG_TAIL_LINES:] if log.exists() else []
                print(f"--- member {member.member_id} ({member.endpoint}), the last {len(lines)} lines of {log}:",
                      *lines, sep="\n", file=sys.stderr)
