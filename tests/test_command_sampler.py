"""The sampler that counts live commands from pid files (ops/commands.py) must not fail on a process that ends
while it is being looked at: CI once saw `/proc/PID/stat` open and then the read fail with ESRCH."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from leader_elect.ops.commands import Children, alive

pytestmark = pytest.mark.processes  # one short-lived child process


def test_a_process_reaped_between_the_open_and_the_read_of_its_stat_is_not_alive(
        monkeypatch: pytest.MonkeyPatch) -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert alive(child.pid)

        def reaped(self: Path, *args: object, **kwargs: object) -> str:
            raise ProcessLookupError(3, "No such process")  # what the kernel answers then

        with monkeypatch.context() as patch:
            patch.setattr(Path, "read_text", reaped)
            assert not alive(child.pid)
    finally:
        child.kill()
        child.wait()
    assert not alive(child.pid)


def test_the_sampler_drops_a_command_whose_process_is_gone(tmp_path: Path) -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / f"{child.pid}-7-1.pid").write_text("")
        children = Children(tmp_path)
        assert children.live() == [(child.pid, 7)]
    finally:
        child.kill()
        child.wait()
    assert children.live() == []
