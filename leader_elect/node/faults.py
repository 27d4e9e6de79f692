"""Fault injection at the transport edge: drop and delay outgoing peer messages.

For tests and drills only (``--drop-probability``, ``--delay-ms``). It sits between the
daemon and its sockets, never in the core: the member state machine computes and the
recording records exactly what it would without faults; the network then loses or
delays some of it, as a real lossy link would.
"""

from __future__ import annotations

import heapq
import itertools
import random
from dataclasses import dataclass, field


@dataclass
class FaultInjector:
    drop_probability: float = 0.0
    delay_ms: float = 0.0
    seed: int | None = None
    dropped: int = 0
    _queue: list[tuple[float, int, str, list[bytes]]] = field(default_factory=list)
    _order: itertools.count = field(default_factory=itertools.count)

    def __post_init__(self) -> None:
        if not 0 <= self.drop_probability < 1:
            raise ValueError(f"drop probability {self.drop_probability!r} must be in [0, 1)")
        if self.delay_ms < 0:
            raise ValueError(f"delay {self.delay_ms!r} ms must be >= 0")
        self._random = random.Random(self.seed)

    @property
    def active(self) -> bool:
        return self.drop_probability > 0 or self.delay_ms > 0

    def submit(self, now: float, endpoint: str, frames: list[bytes]) -> list[tuple[str, list[bytes]]]:
        """What may go out now: nothing if dropped or delayed, else this message."""
        if self.drop_probability and self._random.random() < self.drop_probability:
            self.dropped += 1
            return []
        if self.delay_ms <= 0:
            return [(endpoint, frames)]
        heapq.heappush(self._queue, (now + self.delay_ms / 1000.0, next(self._order), endpoint, frames))
        return []

    def due(self, now: float) -> list[tuple[str, list[bytes]]]:
        ready = []
        while self._queue and self._queue[0][0] <= now:
            _, _, endpoint, frames = heapq.heappop(self._queue)
            ready.append((endpoint, frames))
        return ready

    def next_due(self) -> float | None:
        return self._queue[0][0] if self._queue else None
