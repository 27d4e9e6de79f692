"""Scripts and probes: `leader --wait`, `is-leader` exit codes, `/healthz` and `/leader` over HTTP."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from leader_elect.ops.local import LocalCluster, wait_until
from leader_elect.ops.ports import free_port

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


def cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "leader_elect", *args], capture_output=True, text=True,
                          timeout=timeout)


def http(port: int, path: str) -> tuple[int, dict]:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def test_wait_is_leader_and_http_probes(tmp_path: Path) -> None:
    ports = {3: free_port(), 6: free_port()}
    with LocalCluster(tmp_path) as cluster:
        # Alone, member 3 does not lead itself before isolation_ticks (30 s here, so that a slow start on a
        # loaded machine cannot use them up): --wait gives up with exit 1, once it answers at all.
        three = cluster.add(3, extra={"metrics_port": ports[3], "isolation_ticks": 3000})
        wait_until(three.view, timeout=60, what="member 3 to answer")
        waited = cli("leader", "--connect", three.endpoint, "--wait", "--timeout", "0.5")
        assert waited.returncode == 1 and "no stable leader" in waited.stderr, waited.stderr
        six = cluster.add(6, [three], extra={"metrics_port": ports[6]})
        waited = cli("leader", "--connect", six.endpoint, "--wait", "--timeout", "60", "--json")
        assert waited.returncode == 0, waited.stderr
        assert json.loads(waited.stdout)["state"] == "stable" and json.loads(waited.stdout)["leader"] == 3
        cluster.wait_for_leader(3)
        assert cli("is-leader", "--connect", three.endpoint).returncode == 0
        assert cli("is-leader", "--connect", six.endpoint, "--quiet").returncode == 1
        assert cli("is-leader", "--connect", "localhost:1").returncode == 2
        unreachable = cli("is-leader", "--connect", f"tcp://127.0.0.1:{free_port()}", "--timeout", "0.5")
        assert unreachable.returncode == 3 and "no reply" in unreachable.stderr
        wait_until(lambda: http(ports[3], "/leader")[0] == 200, timeout=30, what="/leader to say 200 on 3")
        status, view = http(ports[3], "/leader")
        assert view["member"] == 3 and view["leader"] == 3 and view["is_leader"] and view["state"] == "stable"
        status, view = http(ports[6], "/leader")
        assert status == 503 and view["member"] == 6 and not view["is_leader"]
        status, health = http(ports[6], "/healthz")
        assert status == 200 and health["ok"] and health["snapshot_age_s"] < 5
        assert urllib.request.urlopen(f"http://127.0.0.1:{ports[6]}/metrics", timeout=5).status == 200


def test_step_down_hands_leadership_to_the_next_minimum_and_takes_it_back(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring([3, 6, 4])
        cluster.wait_for_leader(3, timeout=90)
        done = cli("step-down", "--connect", members[0].endpoint, "--for", "6", "--json")
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout) == {"election": "default", "id": 3, "for_s": 6.0}
        cluster.wait_for_leader(4, timeout=60)
        stepping = members[0].status()["stepping_down"]
        assert stepping["back_to"] == 3 and 0 <= stepping["s_left"] <= 6
        cluster.wait_for_leader(3, timeout=90)  # back after its time
        assert members[0].status()["stepping_down"] is None and members[0].view()["member"] == 3
        assert cli("step-down", "--connect", members[0].endpoint, "--for", "0").returncode == 2


def test_every_member_learns_the_leaders_advertised_value_and_never_another_members(tmp_path: Path) -> None:
    """A line 3 - 6 - 4 - 8 (member 8 three hops from the leader), every member advertising its address."""
    with LocalCluster(tmp_path) as cluster:
        members = []
        for member_id in (3, 6, 4, 8):
            members.append(cluster.add(member_id, members[-1:], extra={"advertise": f'"http://m{member_id}:80"'}))
        cluster.wait_for_leader(3, timeout=90)
        seen: list[dict] = []

        def everyone_shows(leader: int) -> bool:
            views = [m.view() for m in cluster.alive()]
            seen.extend(views)
            return all(v["leader"] == leader and v["leader_value"] == f"http://m{leader}:80" for v in views)

        wait_until(lambda: everyone_shows(3), timeout=60, what="every member to show the leader's value")
        members[0].signal(9)
        wait_until(lambda: everyone_shows(4), timeout=90, what="the next leader's value everywhere")
        wrong = [v for v in seen if v["leader_value"] is not None and v["leader_value"] != f"http://m{v['leader']}:80"]
        assert not wrong, wrong[:3]
        assert "at http://m4:80" in cli("leader", "--connect", members[3].endpoint).stdout
        assert cli("member", "--id", "5", "--bind", f"tcp://127.0.0.1:{free_port()}", "--advertise", "a\nb",
                   "--no-record").returncode == 2
