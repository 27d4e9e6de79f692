"""Hosts of our own for partition tests: one network namespace per member, joined by veth pairs
to a bridge in a namespace of its own, all created here and deleted here.

Traffic only flows between the lab's own addresses (10.X.0.1 .. 10.X.0.N, X chosen at
random and checked unused); nothing touches the machine's own namespace but the `ip` and
`nft` commands that build and remove the lab. Members are queried through a small probe
process inside their own namespace, so they answer even while a cut isolates them.
Cuts are nftables drop rules (TCP connections hang, as on a real network, instead of
closing) or a link set down; loss is `numgen random mod 100 < P drop`.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

PROBE = r"""
import json, sys, zmq
from leader_elect.node import client
from leader_elect.core.protocol import StatusRequest
for line in sys.stdin:
    ask = json.loads(line)
    try:
        if ask["what"] == "status":
            answer = client.request(ask["endpoint"], StatusRequest(), ask["timeout"]).data
        else:
            answer = client.leader(ask["endpoint"], ask["timeout"])
    except client.Unreachable as error:
        answer = {"unreachable": str(error)}
    print(json.dumps(answer), flush=True)
"""
NFT_TABLE = "le_lab"


def lab_unavailable() -> str | None:
    """Why this machine cannot run the lab, or None. CI sets LEADER_ELECT_REQUIRE_NETNS=1 to fail instead."""
    if sys.platform != "linux" or os.geteuid() != 0:
        return "network namespaces need root on Linux"
    for tool in ("ip", "nft"):
        if shutil.which(tool) is None:
            return f"`{tool}` is not installed (Debian packages iproute2, nftables; .ci/run installs them)"
    return None


def require_lab() -> None:
    reason = lab_unavailable()
    if reason is None:
        return
    if os.environ.get("LEADER_ELECT_REQUIRE_NETNS") == "1":
        pytest.fail(f"the partition lab is required here but cannot run: {reason}")
    pytest.skip(reason)


def _run(*command: str) -> str:
    done = subprocess.run(command, capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}: {done.stderr.strip()}")
    return done.stdout


@dataclass
class Lab:
    hosts: int
    tag: str = field(default_factory=lambda: f"{os.getpid() % 10000}{random.randrange(100, 1000)}")
    namespaces: list[str] = field(default_factory=list)
    probes: dict[int, subprocess.Popen] = field(default_factory=dict)

    def __post_init__(self) -> None:
        used = _run("ip", "-o", "addr")
        candidates = [n for n in range(200, 255) if f" 10.{n}.0." not in used]
        self.net = random.choice(candidates)
        self.bridge = f"le{self.tag}br"

    def ns(self, host: int) -> str:
        return f"le{self.tag}h{host}"

    def address(self, host: int) -> str:
        return f"10.{self.net}.0.{host}"

    def __enter__(self) -> Lab:
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _build(self) -> None:
        _run("ip", "netns", "add", self.bridge)
        self.namespaces.append(self.bridge)
        _run("ip", "-n", self.bridge, "link", "add", "br0", "type", "bridge")
        _run("ip", "-n", self.bridge, "link", "set", "br0", "up")
        for host in range(1, self.hosts + 1):
            ns = self.ns(host)
            _run("ip", "netns", "add", ns)
            self.namespaces.append(ns)
            _run("ip", "-n", ns, "link", "set", "lo", "up")
            # Both ends are created inside the member's namespace, then one end moves to the bridge's.
            _run("ip", "-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"p{host}")
            _run("ip", "-n", ns, "link", "set", f"p{host}", "netns", self.bridge)
            _run("ip", "-n", self.bridge, "link", "set", f"p{host}", "master", "br0")
            _run("ip", "-n", self.bridge, "link", "set", f"p{host}", "up")
            _run("ip", "-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
            _run("ip", "-n", ns, "link", "set", "eth0", "up")
            _run("ip", "netns", "exec", ns, "nft", "add", "table", "inet", NFT_TABLE)
            for chain, hook in (("in", "input"), ("out", "output")):
                _run("ip", "netns", "exec", ns, "nft", "add", "chain", "inet", NFT_TABLE, chain,
                     f"{{ type filter hook {hook} priority 0 ; }}")

    def close(self) -> None:
        for probe in self.probes.values():
            if probe.poll() is None:
                probe.kill()
            probe.wait(10)
        self.probes.clear()
        for ns in reversed(self.namespaces):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)
        self.namespaces.clear()

    # --- members ------------------------------------------------------------------

    def launcher(self, host: int) -> list[str]:
        """``python -m leader_elect`` inside a host (``ip netns exec`` execs: the PID is the member's)."""
        return ["ip", "netns", "exec", self.ns(host), sys.executable, "-m", "leader_elect"]

    def ask(self, host: int, endpoint: str, what: str = "leader", timeout: float = 1.0) -> dict | None:
        """A member's view, asked from inside ``host``; None if it did not answer."""
        probe = self.probes.get(host)
        if probe is None or probe.poll() is not None:
            probe = self.probes[host] = subprocess.Popen(
                ["ip", "netns", "exec", self.ns(host), sys.executable, "-c", PROBE], stdin=subprocess.PIPE,
                stdout=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[1])
        assert probe.stdin is not None and probe.stdout is not None
        probe.stdin.write(json.dumps({"endpoint": endpoint, "what": what, "timeout": timeout}) + "\n")
        probe.stdin.flush()
        answer = json.loads(probe.stdout.readline())
        return None if "unreachable" in answer else answer

    # --- faults -------------------------------------------------------------------

    def _nft(self, host: int, *rule: str) -> None:
        _run("ip", "netns", "exec", self.ns(host), "nft", *rule)

    def cut(self, side: list[int], other: list[int]) -> None:
        """Drop every packet between the two sides, both ways, on both sides (connections hang)."""
        for here, there in ((side, other), (other, side)):
            addresses = "{ " + ", ".join(self.address(h) for h in there) + " }"
            for host in here:
                self._nft(host, "add", "rule", "inet", NFT_TABLE, "in", "ip", "saddr", addresses, "drop")
                self._nft(host, "add", "rule", "inet", NFT_TABLE, "out", "ip", "daddr", addresses, "drop")

    def lose(self, host: int, other: int, percent: int) -> None:
        """Drop ``percent`` % of the packets ``host`` receives from ``other``, at random."""
        self._nft(host, "add", "rule", "inet", NFT_TABLE, "in", "ip", "saddr", self.address(other),
                  "numgen", "random", "mod", "100", "<", str(percent), "drop")

    def heal(self) -> None:
        for host in range(1, self.hosts + 1):
            for chain in ("in", "out"):
                self._nft(host, "flush", "chain", "inet", NFT_TABLE, chain)

    def link(self, host: int, up: bool) -> None:
        """The host's cable: its bridge port down (a hang, not a close) or up again."""
        _run("ip", "-n", self.bridge, "link", "set", f"p{host}", "up" if up else "down")
