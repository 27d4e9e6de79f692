"""systemd's notify protocol (sd_notify(3)), spoken by hand: a datagram to ``$NOTIFY_SOCKET`` says READY=1
once the member listens and has read out its first leader view, STATUS= with that view when it changes,
STOPPING=1 when it leaves, and WATCHDOG=1 from the loop at half ``$WATCHDOG_USEC``, so that systemd
kills and restarts a member whose loop hangs (and a stalled leader's `run` command dies with it).

Without ``$NOTIFY_SOCKET`` (not started by systemd with Type=notify) every call does nothing. The
variables are removed from the environment once read, as sd_notify's ``unset_environment`` does, so a
`run` command does not speak for the member.
"""

from __future__ import annotations

import os
import socket

NOTIFY_VARIABLES = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")


class Notifier:
    """What the daemon tells systemd; ``enabled`` False (and every call a no-op) without a notify socket."""

    def __init__(self, address: str | None = None, watchdog_s: float | None = None) -> None:
        self._socket: socket.socket | None = None
        self._address: str | bytes | None = None
        if address:
            # "@name" is a socket in the abstract namespace (a leading NUL byte), as systemd hands them out.
            self._address = b"\0" + address[1:].encode() if address.startswith("@") else address
            self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._socket.setblocking(False)
        #: Seconds between WATCHDOG=1 pings (half of what systemd waits), or None: no watchdog.
        self.ping_every_s = watchdog_s / 2.0 if self._socket is not None and watchdog_s else None
        self._next_ping = 0.0
        self._status: str | None = None
        self.ready = False
        self.failures = 0  # datagrams systemd's socket did not take (a full queue, a socket gone)

    @classmethod
    def from_environment(cls, environ: dict[str, str] | None = None) -> Notifier:
        """The notifier systemd asked for in this process's environment (then taken out of it)."""
        env = os.environ if environ is None else environ
        address, usec, pid = (env.pop(name, None) for name in NOTIFY_VARIABLES)
        watchdog_s = None
        if usec and (not pid or pid == str(os.getpid())):  # WATCHDOG_PID names the process meant
            try:
                watchdog_s = int(usec) / 1e6 if int(usec) > 0 else None
            except ValueError:
                watchdog_s = None
        return cls(address, watchdog_s)

    @property
    def enabled(self) -> bool:
        return self._socket is not None

    def _send(self, text: str) -> None:
        if self._socket is None:
            return
        try:
            self._socket.sendto(text.encode(), self._address)  # type: ignore[arg-type]
        except OSError:
            self.failures += 1

    def update(self, status: str) -> None:
        """READY=1 with the first status, then STATUS= whenever it changes."""
        if status == self._status and self.ready:
            return
        self._status = status
        self._send(f"STATUS={status}" if self.ready else f"READY=1\nSTATUS={status}")
        self.ready = True

    def next_ping(self) -> float | None:
        """When (time.monotonic()) the next WATCHDOG=1 is due, or None without a watchdog."""
        return self._next_ping if self.ping_every_s is not None else None

    def ping(self, now: float) -> None:
        """WATCHDOG=1 if one is due at ``now``: called from the loop, so a loop that hangs stops pinging."""
        if self.ping_every_s is not None and now >= self._next_ping:
            self._send("WATCHDOG=1")
            self._next_ping = now + self.ping_every_s

    def stopping(self) -> None:
        self._send("STOPPING=1")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None
