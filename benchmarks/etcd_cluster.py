"""A 3-member etcd on 127.0.0.1, the anchor the benchmarks compare with (Debian package etcd-server).

Started with a given heartbeat and election timeout, asked who leads over its HTTP JSON
gateway (``POST /v3/maintenance/status``: the answering member's ID and the leader it
knows), its leader killed with -9 and restarted. Every process is stopped by its PID,
also on failure. ``available()`` says whether ``etcd`` is on the PATH.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from leader_elect.ops.ports import free_port
from leader_elect.ops.processes import stop_all

DEFAULT_TIMING = (100, 1000)  # etcd's defaults: heartbeat 100 ms, election timeout 1000 ms
TUNED_TIMING = (10, 100)


def available() -> bool:
    return shutil.which("etcd") is not None


class EtcdCluster:
    def __init__(self, heartbeat_ms: int = DEFAULT_TIMING[0], election_ms: int = DEFAULT_TIMING[1]) -> None:
        self.heartbeat_ms, self.election_ms = heartbeat_ms, election_ms
        self.ports = [(free_port(), free_port()) for _ in range(3)]
        self.processes: list[subprocess.Popen | None] = [None, None, None]
        self._workdir = tempfile.TemporaryDirectory()

    def __enter__(self) -> EtcdCluster:
        try:
            for i in range(3):
                self.start(i)
            self.wait_for_leader(exclude=None, timeout=60.0)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *_: object) -> None:
        stop_all([p for p in self.processes if p is not None], graceful=True)
        self._workdir.cleanup()

    def start(self, i: int) -> None:
        etcd = shutil.which("etcd")
        assert etcd is not None, "etcd is not on the PATH"
        client, peer = self.ports[i]
        initial = ",".join(f"e{j}=http://127.0.0.1:{p}" for j, (_, p) in enumerate(self.ports))
        data = Path(self._workdir.name) / f"e{i}"
        self.processes[i] = subprocess.Popen(
            [etcd, "--name", f"e{i}", "--data-dir", str(data),
             "--heartbeat-interval", str(self.heartbeat_ms), "--election-timeout", str(self.election_ms),
             "--listen-client-urls", f"http://127.0.0.1:{client}", "--advertise-client-urls",
             f"http://127.0.0.1:{client}", "--listen-peer-urls", f"http://127.0.0.1:{peer}",
             "--initial-advertise-peer-urls", f"http://127.0.0.1:{peer}", "--initial-cluster", initial,
             "--initial-cluster-state", "existing" if data.exists() else "new"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def pids(self) -> list[int]:
        return [p.pid for p in self.processes if p is not None]

    def status(self, i: int) -> tuple[str, str] | None:
        """(this member's ID, the leader's ID) as member ``i`` sees them; None if it does not answer."""
        request = urllib.request.Request(f"http://127.0.0.1:{self.ports[i][0]}/v3/maintenance/status", b"{}",
                                         {"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=0.5) as answer:
                body = json.loads(answer.read())
        except (OSError, ValueError):
            return None
        return str(body.get("header", {}).get("member_id", "")), str(body.get("leader", "0"))

    def leader_index(self) -> int | None:
        """The member that reports itself leader."""
        for i, process in enumerate(self.processes):
            if process is None or process.poll() is not None:
                continue
            seen = self.status(i)
            if seen is not None and seen[1] != "0" and seen[0] == seen[1]:
                return i
        return None

    def wait_for_leader(self, exclude: int | None, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            leader = self.leader_index()
            if leader is not None and leader != exclude:
                return leader
            time.sleep(0.005)
        raise TimeoutError(f"no etcd leader within {timeout} s")

    def kill_leader_ms(self) -> float:
        """kill -9 of the leader; ms until a survivor reports itself leader. The killed member is then
        restarted and caught up before this returns, so trials follow one another cleanly."""
        leader = self.wait_for_leader(None, 60.0)
        process = self.processes[leader]
        assert process is not None
        killed_at = time.monotonic()
        process.kill()
        self.wait_for_leader(exclude=leader, timeout=60.0)
        took = (time.monotonic() - killed_at) * 1000.0
        process.wait(10)
        self.start(leader)
        deadline = time.monotonic() + 60.0
        while self.status(leader) is None or self.status(leader)[1] == "0":  # type: ignore[index]
            if time.monotonic() > deadline:
                raise TimeoutError("the restarted etcd member did not rejoin")
            time.sleep(0.05)
        time.sleep(3 * self.election_ms / 1000.0)  # let it settle as a follower before the next kill
        return took
