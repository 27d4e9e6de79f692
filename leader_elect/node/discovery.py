"""Seeds from DNS (``--peers-dns NAME[:PORT]``): the A records of NAME, or for a name that starts with ``_``
its SRV records (each target's A records, at the target's port), looked up again every few seconds, so
that members that come and go, such as a StatefulSet's pods behind a headless Service, are found without
restarting anyone.

A lookup can block for seconds, so it runs in a thread of its own; the daemon's loop takes the results
(``take``) and hands the member the seeds as an input (``SetSeeds``), which the recording keeps, so a
replay needs no DNS. A name that does not resolve, or names no member but this one, is reported and tried
again; the last seeds found are kept meanwhile. The member's own address (its ``--bind``, and this host's
addresses at that port) is left out. AAAA records are not used: the transport speaks IPv4.
"""

from __future__ import annotations

import queue
import socket
import threading
from typing import NamedTuple

from ..core import defaults

LOOKUP_TIMEOUT_S = 2.0


class Found(NamedTuple):
    """One lookup's outcome: the seeds found (sorted), or why there are none this time."""

    seeds: tuple[str, ...] | None
    error: str | None = None


def _addresses(resolver, name: str) -> list[str]:  # noqa: ANN001 - a dns.resolver.Resolver
    import dns.resolver

    try:
        return sorted(record.address for record in resolver.resolve(name, "A", search=True))
    except dns.resolver.NoAnswer:
        return []


def lookup(resolver, name: str, port: int) -> tuple[str, ...]:  # noqa: ANN001
    """The endpoints NAME stands for: ``tcp://A:PORT`` for its A records, or per SRV record its target's."""
    import dns.resolver

    if name.startswith("_"):
        try:
            records = resolver.resolve(name, "SRV", search=True)
        except dns.resolver.NoAnswer:
            return ()
        targets = [(str(r.target).rstrip("."), r.port) for r in records]
        found = {f"tcp://{address}:{srv_port}" for target, srv_port in targets
                 for address in _addresses(resolver, target)}
    else:
        found = {f"tcp://{address}:{port}" for address in _addresses(resolver, name)}
    return tuple(sorted(found))


def own_addresses(bind: str) -> set[str]:
    """The addresses this member answers at: its ``--bind`` host, and this host's own addresses."""
    host = bind[len("tcp://"):].rpartition(":")[0]
    addresses = {host}
    try:
        addresses |= {info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
    except OSError:
        pass
    return addresses


class DnsSeeds:
    """Looks NAME up every ``every_s`` in a daemon thread; the loop takes what changed with ``take``."""

    def __init__(self, name: str, port: int, bind: str, every_s: float = defaults.PEERS_DNS_EVERY_S,
                 server: tuple[str, int] | None = None) -> None:
        self.name, self.port, self.bind, self.every_s, self.server = name, port, bind, every_s, server
        self._results: queue.SimpleQueue[Found] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"dns {name}", daemon=True)
        self.lookups = 0

    def start(self) -> None:
        self._thread.start()

    def _resolver(self):  # noqa: ANN202
        import dns.resolver

        resolver = dns.resolver.Resolver(configure=self.server is None)
        if self.server is not None:
            resolver.nameservers = [self.server[0]]
            resolver.port = self.server[1]
        resolver.lifetime = LOOKUP_TIMEOUT_S
        return resolver

    def _run(self) -> None:
        import dns.exception

        own_port = self.bind.rpartition(":")[2]
        own = {self.bind} | {f"tcp://{a}:{own_port}" for a in own_addresses(self.bind)}
        last: Found | None = None
        resolver = self._resolver()
        while not self._stop.is_set():
            try:
                every = lookup(resolver, self.name, self.port)
                seeds = tuple(s for s in every if s not in own)
                found = Found(seeds) if seeds else \
                    Found(None, f"{self.name} names only this member" if every else f"{self.name} has no record")
            except dns.exception.DNSException as error:
                found = Found(None, f"{self.name} does not resolve: {type(error).__name__}: {error}")
            self.lookups += 1
            if found != last:  # a change: the seeds, or a new reason why there are none
                self._results.put(found)
                last = found
            self._stop.wait(self.every_s)

    def take(self) -> list[Found]:
        """What the lookups found since the last call, oldest first (usually nothing)."""
        taken = []
        while True:
            try:
                taken.append(self._results.get_nowait())
            except queue.Empty:
                return taken

    def close(self) -> None:
        self._stop.set()
