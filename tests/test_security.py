"""CurveZMQ with real member processes: only allowed keys get in, the allowlist reloads live,
a peer may speak only for its own endpoint, and every refusal is counted."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import zmq

from leader_elect.core.protocol import Estimate, LeaderRequest, SetIdRequest, encode
from leader_elect.node import client
from leader_elect.node.keys import KeyRing, generate, keys_for_client, own_member_key
from leader_elect.ops.local import OPERATOR_KEY, LocalCluster, wait_until, watching

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


def cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "leader_elect", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_keys_generate_writes_a_private_secret_and_refuses_bad_input(tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    done = cli("keys", "generate", str(keys), "--name", "m1", "--endpoint", "tcp://127.0.0.1:5001", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["role"] == "member"
    assert stat.S_IMODE(os.stat(keys / "m1.key_secret").st_mode) == 0o600
    assert cli("keys", "generate", str(keys), "--name", "ops").returncode == 0
    ring = KeyRing.load(keys)
    assert {(k.name, k.role, k.endpoint) for k in ring.keys} == {("m1", "member", "tcp://127.0.0.1:5001"),
                                                                ("ops", "client", None)}
    assert own_member_key(keys, "tcp://127.0.0.1:5001")[0] == ring.for_endpoint("tcp://127.0.0.1:5001").public
    for args, words in [(["--name", "m1"], "refusing to overwrite"), (["--name", "../x"], "may hold only"),
                        (["--name", "m2", "--endpoint", "udp://x"], "tcp://HOST:PORT")]:
        bad = cli("keys", "generate", str(keys), *args)
        assert bad.returncode == 2 and words in bad.stderr, bad.stderr
    generate(keys, "m3", "tcp://127.0.0.1:5001")
    with pytest.raises(ValueError, match="one member key per endpoint"):
        KeyRing.load(keys)


def test_a_keyed_cluster_elects_and_answers_only_allowed_keys(tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    with LocalCluster(tmp_path, keys=keys) as cluster:
        members = cluster.ring([4, 7, 5])
        cluster.wait_for_leader(4, timeout=90)
        target = members[1]
        # No CURVE at all: the handshake fails, nothing is answered, every attempt is counted.
        with pytest.raises(client.Unreachable):
            client.request(target.endpoint, LeaderRequest(), 1.0)
        # CURVE with a key that is not on the allowlist: ZAP refuses it.
        generate(tmp_path / "stranger", "stranger")
        shutil.copy(keys / f"m{target.port}.key", tmp_path / "stranger")
        stranger = keys_for_client(tmp_path / "stranger", target.endpoint, "stranger")
        with pytest.raises(client.Unreachable):
            client.request(target.endpoint, SetIdRequest(1), 1.0, stranger)
        rejects = wait_until(lambda: (r := target.status()["counters"]["rejects"]).get("auth-denied") and
                             r.get("handshake-failed") and r, timeout=30, what="both refusals to be counted")
        assert rejects["auth-denied"] >= 1 and rejects["handshake-failed"] >= 1
        assert "not on the allowlist" in (tmp_path / f"member-{target.port}.log").read_text()
        # The operators' key may do everything; a member's key only read-only questions.
        done = cli("set-id", "9", "--connect", target.endpoint, "--keys", str(keys), "--key-name", OPERATOR_KEY)
        assert done.returncode == 0, done.stderr
        member_key = keys_for_client(keys, target.endpoint, f"m{members[0].port}")
        assert client.request(target.endpoint, LeaderRequest(), 2.0, member_key).kind == "leader"
        refused = client.request(target.endpoint, SetIdRequest(1), 2.0, member_key)
        assert refused.kind == "error" and "forbidden" in refused.data["error"]
        assert target.view()["member"] == 9
        cluster.wait_for_leader(4, timeout=90)
        # WATCH over CURVE with the operators' key: subscribed, then pushed the change that follows.
        with watching(target.endpoint, "--keys", str(keys), "--key-name", OPERATOR_KEY, "--count", "1") as watcher:
            done = cli("set-id", "3", "--connect", target.endpoint, "--keys", str(keys), "--key-name", OPERATOR_KEY)
            assert done.returncode == 0, done.stderr
            change = watcher.next_record(90)
            assert change is not None and change["kind"] == "leader-changed" and change["member"] == 3
            assert watcher.next_record() is None and watcher.process.wait(timeout=30) == 0


def _estimate_from(keys: Path, name: str, identity: str, target: str, claimed: str, x: float) -> None:
    """Send ESTIMATEs as member key ``name`` with routing identity ``identity``, claiming ``claimed``."""
    ring = KeyRing.load(keys)
    public, secret = own_member_key(keys, ring.by_name(name).endpoint)
    socket = zmq.Context.instance().socket(zmq.DEALER)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.IDENTITY, identity.encode())
    socket.setsockopt(zmq.CURVE_SECRETKEY, secret)
    socket.setsockopt(zmq.CURVE_PUBLICKEY, public)
    socket.setsockopt(zmq.CURVE_SERVERKEY, ring.for_endpoint(target).public)
    socket.connect(target)
    try:
        for tick in range(50):
            socket.send_multipart(encode(Estimate(1, claimed, tick, x)))
    finally:
        socket.close(linger=2000)


def test_a_member_key_speaks_only_for_its_own_endpoint(tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    with LocalCluster(tmp_path, keys=keys) as cluster:
        first, second, third = cluster.ring([4, 7, 5])
        cluster.wait_for_leader(4, timeout=90)
        # Member 7's key, claiming to be member 5, pushing an estimate of 1 at member 4.
        _estimate_from(keys, f"m{second.port}", third.endpoint, first.endpoint, third.endpoint, 1.0)
        wait_until(lambda: first.status()["counters"]["rejects"].get("key-mismatch", 0) >= 50, timeout=30,
                   what="the forged estimates to be refused")
        cluster.wait_for_leader(4, timeout=30)
        assert first.view()["estimate"] > 3.9


def test_an_unlisted_member_cannot_join_until_allowed_and_is_shut_out_when_revoked(tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    with LocalCluster(tmp_path, keys=keys) as cluster:
        members = cluster.ring([4, 7, 5])
        cluster.wait_for_leader(4, timeout=90)
        # An intruder with its own key and the members' public keys claims the lowest ID.
        own = tmp_path / "intruder"
        own.mkdir()
        for public in keys.glob("m*.key"):
            shutil.copy(public, own)
        intruder = cluster.add(1, [members[0]], keys=own)
        wait_until(lambda: members[0].status()["counters"]["rejects"].get("auth-denied", 0) >= 2, timeout=30,
                   what="the intruder to be refused")
        leaders = {m.view()["leader"] for m in members}
        assert leaders == {4}, leaders
        # Allowed without a restart: copy its public key into the cluster's key directory.
        shutil.copy(own / f"m{intruder.port}.key", keys)
        wait_until(lambda: {m.view()["leader"] for m in members} == {1}, timeout=90,
                   what="the newly allowed member to be elected")
        # Revoked: its messages are refused from then on, and the rest elect 4 again.
        (keys / f"m{intruder.port}.key").unlink()
        wait_until(lambda: all(m.view()["leader"] == 4 and m.view()["state"] == "stable" for m in members),
                   timeout=90, what="the cluster to forget the revoked member")
        assert members[0].status()["counters"]["rejects"].get("revoked-key", 0) >= 1


def test_with_keys_the_forged_identity_of_the_one_leader_issue_is_refused_outright(tmp_path: Path) -> None:
    """tests/test_links.py's forgery (member 5's routing identity and endpoint, no key) against keyed
    members: the handshake fails, nothing reaches the state machine, the line keeps its leader."""
    keys = tmp_path / "keys"
    with LocalCluster(tmp_path, keys=keys) as cluster:
        three = cluster.add(3)
        five = cluster.add(5, [three])
        cluster.add(8, [five])
        cluster.wait_for_leader(3, timeout=90)
        socket = zmq.Context.instance().socket(zmq.DEALER)
        socket.setsockopt(zmq.LINGER, 0)
        socket.setsockopt(zmq.IDENTITY, five.endpoint.encode())
        socket.connect(three.endpoint)
        try:
            socket.send_multipart(encode(Estimate(5, five.endpoint, 2**53, 0.6)))
            wait_until(lambda: three.status()["counters"]["rejects"].get("handshake-failed", 0) >= 1, timeout=30,
                       what="the forger's handshake to fail")
        finally:
            socket.close()
        cluster.wait_for_leader(3, timeout=30)
        assert {n["id"] for n in three.status()["neighbours"]} == {5}
        assert three.status()["counters"]["messages_in"] > 0


def test_a_member_without_its_own_key_refuses_to_start(tmp_path: Path) -> None:
    from leader_elect.ops.ports import free_port

    endpoint = f"tcp://127.0.0.1:{free_port()}"
    generate(tmp_path / "keys", "other", "tcp://127.0.0.1:1")
    for keys, words in [(tmp_path / "keys", "no secret key for endpoint"), (tmp_path / "nowhere", "not a directory")]:
        done = cli("member", "--id", "3", "--bind", endpoint, "--keys", str(keys), "--no-record", timeout=30)
        assert done.returncode == 2 and words in done.stderr, done.stderr


def test_a_broken_allowlist_is_logged_and_the_previous_one_kept(tmp_path: Path) -> None:
    """Unit test of the reload rule (auth.CurveGuard, one in-process ZeroMQ context)."""
    from leader_elect.node.auth import CurveGuard

    keys = tmp_path / "keys"
    generate(keys, "m1", "tcp://127.0.0.1:5001")
    generate(keys, "ops")
    logged: list[str] = []
    context = zmq.Context()
    guard = CurveGuard(keys, "tcp://127.0.0.1:5001", context, lambda refusal: None, logged.append)
    try:
        assert len(guard.ring.keys) == 2
        (keys / "broken.key").write_text("metadata\ncurve\n")
        guard.maybe_reload(0.0, force=True)
        assert len(guard.ring.keys) == 2 and "NOT reloaded" in logged[-1]
        (keys / "broken.key").unlink()
        (keys / "ops.key").unlink()
        guard.maybe_reload(0.0, force=True)
        assert [k.name for k in guard.ring.keys] == ["m1"] and "1 revoked" in logged[-1]
        assert guard.check_control(KeyRing.load(tmp_path / "keys").keys[0].public, b"SET-ID").reason == "forbidden"
    finally:
        guard.close()
        context.term()
