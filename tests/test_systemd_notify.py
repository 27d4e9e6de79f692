"""systemd's notify protocol with a notify socket of the test's own (a Unix datagram socket named in
NOTIFY_SOCKET), and a real member process: READY=1 with its leader view, STATUS= as it changes,
WATCHDOG=1 from its loop (woken for it even in a long rest), STOPPING=1 when it leaves; the shipped
unit uses them and passes systemd-analyze verify."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from leader_elect.node.systemd import Notifier
from leader_elect.ops.ports import free_port

UNIT = Path(__file__).parent.parent / "services" / "leader-elect-member.service"


class NotifySocket:
    """A socket systemd would hold: every datagram a member sends, with when it arrived."""

    def __init__(self, path: Path | str) -> None:
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.socket.bind(b"\0" + path[1:].encode() if isinstance(path, str) else str(path))
        self.socket.settimeout(0.5)
        self.seen: list[tuple[float, str]] = []

    def until(self, wanted: str, deadline_s: float = 60.0, sender: subprocess.Popen | None = None) -> str:
        """Read datagrams until one holds ``wanted``; it. Fails at once if ``sender`` has exited."""
        deadline = time.monotonic() + deadline_s
        while time.monotonic() < deadline and (sender is None or sender.poll() is None):
            try:
                text = self.socket.recv(4096).decode()
            except TimeoutError:
                continue
            self.seen.append((time.monotonic(), text))
            if wanted in text:
                return text
        raise AssertionError(f"no {wanted!r} within {deadline_s} s; got {[t for _, t in self.seen]}")

    def close(self) -> None:
        self.socket.close()


def _start(tmp_path: Path, address: str, watchdog_usec: int | None, peers: tuple[str, ...] | list[str] = (),
           member_id: int = 3, rest_ms: float | None = None) -> tuple[subprocess.Popen, str]:
    port = free_port()
    env = {**os.environ, "NOTIFY_SOCKET": address}
    if watchdog_usec is not None:
        env["WATCHDOG_USEC"] = str(watchdog_usec)
    endpoint = f"tcp://127.0.0.1:{port}"
    command = [sys.executable, "-m", "leader_elect", "member", "--id", str(member_id), "--bind", endpoint,
               "--no-record", "--quiet", *[part for p in peers for part in ("--peer", p)],
               *([] if rest_ms is None else ["--detect-ms", str(5 * rest_ms), "--rest-ms", str(rest_ms)])]
    return subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL), endpoint


def _stop(*processes: subprocess.Popen) -> None:
    for process in processes:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=30)


@pytest.mark.processes
def test_ready_status_watchdog_and_stopping_reach_the_notify_socket(tmp_path: Path) -> None:
    notify = NotifySocket(tmp_path / "notify")
    # At rest it runs a round only every 0.5 s: the watchdog (0.2 s, pinged every 0.1 s) must wake it anyway.
    member, endpoint = _start(tmp_path, str(tmp_path / "notify"), watchdog_usec=200_000, rest_ms=500)
    other = None
    try:
        ready = notify.until("READY=1", sender=member)
        assert "STATUS=" in ready
        notify.until("STATUS=leader 3, stable (this member leads)")
        pings = [notify.until("WATCHDOG=1") and notify.seen[-1][0] for _ in range(8)]
        gaps = sorted(b - a for a, b in zip(pings, pings[1:], strict=False))
        assert gaps[len(gaps) // 2] < 0.3, gaps  # a ping every 0.1 s, not one per 0.5-s rest
        # A member with a lower ID joins: the status follows the leader view.
        other, _ = _start(tmp_path, f"@le-test-unused-{os.getpid()}", None, [endpoint], member_id=1)
        notify.until("STATUS=leader 1, stable")
        member.send_signal(signal.SIGTERM)
        notify.until("STOPPING=1")
        assert member.wait(timeout=60) == 0
    finally:
        _stop(member, *([other] if other else []))
        notify.close()


@pytest.mark.processes
def test_an_abstract_notify_socket_and_no_watchdog_unless_asked(tmp_path: Path) -> None:
    address = f"@leader-elect-test-{os.getpid()}-{free_port()}"
    notify = NotifySocket(address)
    member, _ = _start(tmp_path, address, watchdog_usec=None)
    try:
        notify.until("READY=1", sender=member)
        notify.until("STATUS=leader 3, stable")
        with pytest.raises(AssertionError):
            notify.until("WATCHDOG=1", deadline_s=1.5)
    finally:
        _stop(member)
        notify.close()


def test_the_notifier_takes_systemds_variables_out_of_the_environment() -> None:
    env = {"NOTIFY_SOCKET": "@x", "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid()), "OTHER": "1"}
    notifier = Notifier.from_environment(env)
    assert env == {"OTHER": "1"} and notifier.enabled and notifier.ping_every_s == 1.0
    notifier.close()
    elsewhere = Notifier.from_environment({"NOTIFY_SOCKET": "@x", "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"})
    assert elsewhere.enabled and elsewhere.ping_every_s is None  # the watchdog is another process's
    elsewhere.close()
    silent = Notifier.from_environment({})
    assert not silent.enabled and silent.next_ping() is None
    silent.update("leader 1, stable")  # without a socket: nothing to say, nothing raised
    silent.ping(time.monotonic())


def test_the_shipped_unit_is_type_notify_with_a_watchdog_and_passes_systemd_analyze(tmp_path: Path) -> None:
    text = UNIT.read_text()
    assert "Type=notify" in text and "WatchdogSec=" in text and "NotifyAccess=main" in text
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed here (Debian package systemd)")
    # verify checks that ExecStart's program exists: point it at this interpreter's leader-elect.
    program = Path(sys.executable).parent / "leader-elect"
    unit = tmp_path / UNIT.name
    unit.write_text(text.replace("/opt/leader_elect/.venv/bin/leader-elect", str(program)))
    done = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
