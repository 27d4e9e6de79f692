"""Seeds from DNS (--peers-dns): a real DNS server of the test's own on 127.0.0.1 (dnslib), whose records
change while real members run; a name that does not resolve yet is retried, never fatal; the member's
own address is left out; the seeds a member was handed are recorded and replay bit for bit."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path

import dns.resolver
import pytest
from dnslib import QTYPE, RCODE, RR, SRV, A
from dnslib.server import BaseResolver, DNSLogger, DNSServer

from leader_elect.node import client
from leader_elect.node.discovery import DnsSeeds, lookup
from leader_elect.node.settings import SettingsError, build_settings
from leader_elect.ops.local import LocalCluster, wait_until
from leader_elect.ops.processes import toml_value
from leader_elect.record.reader import inputs as record_inputs
from leader_elect.record.reader import read_file

SERVICE = "_peer._tcp.members.test"


class Zone(BaseResolver):
    """A zone the test edits while members ask it: A and SRV records; any other name is NXDOMAIN."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.a: dict[str, list[str]] = {}
        self.srv: dict[str, list[tuple[str, int]]] = {}
        self.asked = 0

    def resolve(self, request, handler):  # noqa: ANN001, ANN201 - dnslib's interface
        reply = request.reply()
        name, kind = str(request.q.qname).rstrip("."), QTYPE[request.q.qtype]
        with self.lock:
            self.asked += 1
            if name not in self.a and name not in self.srv:
                reply.header.rcode = RCODE.NXDOMAIN
            elif kind == "A":
                for address in self.a.get(name, []):
                    reply.add_answer(RR(name, QTYPE.A, rdata=A(address), ttl=0))
            elif kind == "SRV":
                for target, port in self.srv.get(name, []):
                    reply.add_answer(RR(name, QTYPE.SRV, rdata=SRV(0, 0, port, target), ttl=0))
        return reply

    def set_service(self, members: list) -> None:  # noqa: ANN001 - LocalMembers
        with self.lock:
            self.srv[SERVICE] = [(f"m{m.member_id}.members.test", m.port) for m in members]
            self.a.update({f"m{m.member_id}.members.test": ["127.0.0.1"] for m in members})


@pytest.fixture
def zone() -> tuple[Zone, int]:
    records = Zone()
    server = DNSServer(records, port=0, address="127.0.0.1", logger=DNSLogger(logf=lambda _: None))
    server.start_thread()
    try:
        yield records, server.server.server_address[1]
    finally:
        server.stop()
        server.server.server_close()


def _resolver(port: int) -> dns.resolver.Resolver:
    resolver = dns.resolver.Resolver(configure=False)
    resolver.nameservers, resolver.port, resolver.lifetime = ["127.0.0.1"], port, 2.0
    return resolver


def test_a_records_and_srv_records_give_endpoints(zone: tuple[Zone, int]) -> None:
    records, port = zone
    records.a["web.members.test"] = ["127.0.0.1"]
    records.srv[SERVICE] = [("a.members.test", 7001), ("b.members.test", 7002)]
    records.a.update({"a.members.test": ["127.0.0.1"], "b.members.test": ["127.0.0.1"]})
    assert lookup(_resolver(port), "web.members.test", 7700) == ("tcp://127.0.0.1:7700",)
    assert lookup(_resolver(port), SERVICE, 0) == ("tcp://127.0.0.1:7001", "tcp://127.0.0.1:7002")
    with pytest.raises(dns.resolver.NXDOMAIN):
        lookup(_resolver(port), "nobody.members.test", 7700)


def test_the_lookups_leave_out_our_own_address_and_report_changes_only(zone: tuple[Zone, int]) -> None:
    records, port = zone
    seeds = DnsSeeds(SERVICE, 0, "tcp://127.0.0.1:7001", every_s=0.1, server=("127.0.0.1", port))
    seeds.start()
    try:
        first = wait_until(lambda: seeds.take(), 30, what="a first lookup")
        assert first[0].seeds is None and "does not resolve" in (first[0].error or "")
        records.srv[SERVICE] = [("a.members.test", 7001), ("b.members.test", 7002)]
        records.a.update({"a.members.test": ["127.0.0.1"], "b.members.test": ["127.0.0.1"]})
        found = wait_until(lambda: seeds.take(), 30, what="the records")
        assert found[-1].seeds == ("tcp://127.0.0.1:7002",)  # 7001 is ourselves
        asked = records.asked
        wait_until(lambda: records.asked > asked + 4, 30, what="more lookups")
        assert seeds.take() == []  # nothing changed: nothing to hand the member
    finally:
        seeds.close()


@pytest.mark.parametrize("values, message", [
    ({"peers_dns": "bad name!"}, "NAME"), ({"peers_dns": "svc.test:99999"}, "port"),
    ({"peers_dns_server": "10.0.0.1"}, "goes with --peers-dns"),
    ({"peers_dns": "svc.test", "peers_dns_server": "dns.example"}, "IPv4"),
    ({"peers_dns": "svc.test", "peers_dns_every_s": 0}, "peers_dns_every_s")])
def test_bad_dns_settings_are_refused_clearly(values: dict, message: str) -> None:
    with pytest.raises(SettingsError, match=message):
        build_settings({"id": 1, "bind": "tcp://127.0.0.1:7000", **values})


@pytest.mark.processes
def test_members_find_each_other_through_dns_records_that_change(zone: tuple[Zone, int], tmp_path: Path) -> None:
    records, port = zone
    dns_settings = {"peers_dns": toml_value(SERVICE), "peers_dns_server": toml_value(f"127.0.0.1:{port}"),
                    "peers_dns_every_s": "0.3"}
    with LocalCluster(tmp_path) as cluster:
        # The name does not resolve yet: both run on, and keep asking.
        four = cluster.add(4, extra=dns_settings)
        two = cluster.add(2, extra=dns_settings)
        wait_until(lambda: records.asked >= 6, 60, what="the members to ask DNS")
        assert four.process.poll() is None and two.process.poll() is None  # type: ignore[union-attr]
        records.set_service([four, two])  # they find each other: 2 leads
        cluster.wait_for_leader(2)
        # A member with no --peer and no DNS of its own is found once the records name it.
        one = cluster.add(1)
        records.set_service([four, two, one])
        cluster.wait_for_leader(1)
        status = client.status(four.endpoint)
        assert 1 in {n["id"] for n in status["neighbours"]}
        assert sorted(status["seeds"]) == sorted([two.endpoint, one.endpoint])
        assert status["peers_dns"]["name"] == SERVICE and status["peers_dns"]["lookups"] >= 3
        assert status["peers_dns"]["error"] is None
        text = subprocess.run([sys.executable, "-m", "leader_elect", "status", "--connect", four.endpoint],
                              capture_output=True, text=True, timeout=60)
        assert text.returncode == 0 and f"seeds from DNS {SERVICE}" in text.stdout
        for member in (one, two, four):  # SIGTERM: each closes its recording (a kill -9 loses its tail)
            assert member.signal(signal.SIGTERM, timeout=60) == 0
    handed = [item["seeds"] for file in sorted(tmp_path.rglob(f"m{four.port}*.mcap"))
              for entry in read_file(file).entries if entry.topic == "/input"
              for item in record_inputs(entry.data) if item["kind"] == "set-seeds"]
    assert handed and sorted(handed[-1]) == sorted([two.endpoint, one.endpoint])  # as handed over, without itself
    done = subprocess.run([sys.executable, "-m", "leader_elect", "replay", str(tmp_path / "run"), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
