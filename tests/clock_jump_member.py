"""Run ``leader-elect member`` with a wall clock that jumps on demand (for the clock-jump test).

The offset in seconds is read from the file named by LE_CLOCK_OFFSET_FILE, every 20 ms,
and added to time.time and time.time_ns only: the monotonic clock is the kernel's, as it
is when an operator or NTP steps the real wall clock.
"""

from __future__ import annotations

import os
import sys
import threading
import time

_offset = [0.0]
_real_time, _real_time_ns = time.time, time.time_ns


def _follow(path: str) -> None:
    while True:
        try:
            with open(path) as handle:
                _offset[0] = float(handle.read().strip() or 0.0)
        except (OSError, ValueError):
            pass
        time.sleep(0.02)


def main() -> None:
    threading.Thread(target=_follow, args=(os.environ["LE_CLOCK_OFFSET_FILE"],), daemon=True).start()
    time.time = lambda: _real_time() + _offset[0]
    time.time_ns = lambda: _real_time_ns() + int(_offset[0] * 1e9)
    from leader_elect.cli import main as cli_main

    sys.argv = ["leader-elect", *sys.argv[1:]]
    cli_main()


if __name__ == "__main__":
    main()
