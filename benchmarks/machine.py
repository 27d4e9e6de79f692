"""How fast the machine is right now, printed beside a benchmark's rows so that a slow host is not read as slow code.

This machine is shared with other tenants, and rows near the CPU's limit (16 members of 10 elections on
two cores) slow far more than the host does. ``probe_ms`` times a fixed piece of pure Python (the median of a few runs,
not the best: the host's speed moves from one moment to the next, 4.3 to 7.8 ms a run on this machine
within a minute): a larger number than usual means a slower host. ``Steal`` reads the hypervisor's steal
time from /proc/stat over a stretch: the share of the CPUs' time the host gave to others while we were
runnable.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

PROBE_RUNS = 9


def _work() -> float:
    """A fixed mix of what a member's round does in Python: dict lookups, float arithmetic, small tuples."""
    table = {i: (float(i), i) for i in range(64)}
    total = 0.0
    for step in range(20_000):
        value, key = table[step & 63]
        total += value * 1.0001 + key
        table[step & 63] = (total % 97.0, key)
    return total


def probe_ms() -> float:
    """The median of PROBE_RUNS timings of ``_work``, in milliseconds."""
    times = []
    for _ in range(PROBE_RUNS):
        began = time.perf_counter()
        _work()
        times.append(time.perf_counter() - began)
    return statistics.median(times) * 1000.0


def _cpu_times() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs, or (0, 0) where /proc/stat is not readable."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    return (fields[7] if len(fields) > 7 else 0), sum(fields)


class Steal:
    """The share of CPU time stolen by the host between ``Steal()`` and ``share()``."""

    def __init__(self) -> None:
        self._start = _cpu_times()

    def share(self) -> float:
        steal, total = _cpu_times()
        elapsed = total - self._start[1]
        return (steal - self._start[0]) / elapsed if elapsed > 0 else 0.0


def member_code() -> str:
    """Where the members a benchmark starts take ``leader_elect`` from: ``python -m`` puts the working directory
    first on sys.path, ahead of PYTHONPATH, so an A/B of two checkouts must run each from its own directory
    (one that ran both from here measured this checkout twice). Printed in the benchmark's header."""
    found = subprocess.run([sys.executable, "-c", "import leader_elect; print(leader_elect.__file__)"],
                           capture_output=True, text=True, timeout=60)
    return str(Path(found.stdout.strip()).parent) if found.returncode == 0 else f"(not found: {found.stderr[-200:]})"
