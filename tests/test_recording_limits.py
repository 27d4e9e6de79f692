"""Recordings a long-running member can keep: bounded disk, and a full or unwritable disk that
pauses recording instead of taking the election down (leader_elect/record/sink.py)."""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from leader_elect.core.config import MemberConfig
from leader_elect.core.member import Member
from leader_elect.ops.local import LocalCluster, wait_until
from leader_elect.record.reader import read_file
from leader_elect.record.sink import LOG_EVERY_S, RETRY_S, RecordingSink
from leader_elect.record.writer import Recorder, Retention, chain_files

HEADER = {"config": MemberConfig(3, "tcp://127.0.0.1:1").to_dict(), "seeds": [], "tick_ms": 10.0,
          "bind": "tcp://127.0.0.1:1", "process": "test"}


def _rotate(recorder: Recorder, times: int) -> None:
    """Write a little and rotate (flush_ms 0 and rotate_chunks 1: every maybe_flush starts a new file)."""
    for _ in range(times):
        recorder.write("/events", {"input_seq": 1, "kind": "id-changed", "data": {"old": 1, "new": 2}})
        recorder.maybe_flush()


def test_at_the_defaults_a_record_is_on_disk_within_a_flush_and_a_file_spans_five_minutes(tmp_path: Path) -> None:
    """What a kill -9 loses is what was written since the last flush: at the defaults, a record is readable from
    the cut file once DEFAULT_FLUSH_MS has passed, flushes come exactly that far apart on a clock of whole rounds
    (in float seconds they once slipped a round), and a file holds DEFAULT_ROTATE_S of them before the next."""
    from leader_elect.record.writer import DEFAULT_FLUSH_MS, DEFAULT_ROTATE_S

    now = [0]
    recorder = Recorder(tmp_path, "m", "run", HEADER, clock_ns=lambda: now[0], retention=Retention(None, None))
    step_ns = 100_000_000  # a record every 100 ms
    flushed_at: list[int] = []
    while now[0] < 2 * DEFAULT_ROTATE_S * 1e9 + 20 * step_ns:
        recorder.write("/events", {"input_seq": 1, "kind": "id-changed", "data": {"old": 1, "new": 2}})
        before = recorder.unflushed
        recorder.maybe_flush()
        if recorder.unflushed < before:
            flushed_at.append(now[0])
        if len(flushed_at) == 1 and now[0] == flushed_at[0]:  # the first flush: every record so far is readable
            read = read_file(recorder.path)
            assert len(read.topic("/events")) == now[0] // step_ns + 1 and not read.complete
        now[0] += step_ns
    gaps = {b - a for a, b in zip(flushed_at, flushed_at[1:], strict=False)}
    assert gaps == {DEFAULT_FLUSH_MS * 1_000_000}, gaps
    files = chain_files(tmp_path, "m")
    recorder.close()
    assert len(files) == 3  # two finished files of five minutes each, and the third begun
    spans = [read_file(f).entries for f in chain_files(tmp_path, "m")[:2]]
    assert all(abs((e[-1].log_time - e[0].log_time) / 1e9 - DEFAULT_ROTATE_S) <= 0.2 for e in spans)


def test_retention_removes_the_oldest_of_its_own_chain_and_never_the_current_file(tmp_path: Path) -> None:
    other = tmp_path / "other.0000.mcap"
    other.write_bytes(b"x" * 100_000)  # another member's file, in the same run folder
    first = Recorder(tmp_path, "m", "run", HEADER, flush_ms=0, rotate_chunks=1, retention=Retention(None, None))
    _rotate(first, 6)
    size = max(p.stat().st_size for p in chain_files(tmp_path, "m"))
    first.close()
    # Restarted with a limit of about three files: the chain continues and the oldest go.
    second = Recorder(tmp_path, "m", "run", HEADER, flush_ms=0, rotate_chunks=1,
                      retention=Retention(3 * size + size // 2, None))
    _rotate(second, 4)
    files = chain_files(tmp_path, "m")
    assert second.path in files and second.path.exists()
    assert sum(p.stat().st_size for p in files) <= 3 * size + size // 2 + second.path.stat().st_size
    assert [p.name for p in files][-1] == second.path.name and files[0].name != "m.0000.mcap"
    assert second.removed >= 5 and other.exists() and other.stat().st_size == 100_000
    second.close()
    # By age: every finished file older than the limit goes, the current one stays.
    for path in chain_files(tmp_path, "m"):
        os.utime(path, (time.time() - 7200, time.time() - 7200))
    third = Recorder(tmp_path, "m", "run", HEADER, retention=Retention(None, 3600.0))
    assert chain_files(tmp_path, "m") == [third.path] and other.exists()
    third.close()


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_a_failing_disk_pauses_recording_counts_logs_once_a_minute_and_resumes(tmp_path: Path) -> None:
    """Unit test of the sink with a recorder that fails as a full disk does (ENOSPC), then recovers."""
    clock, logged, opened = Clock(), [], []
    full = {"value": True}

    def open_recorder(extra: dict) -> Recorder:
        if full["value"]:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path))
        opened.append(extra)
        return Recorder(tmp_path, "m", "run", {**HEADER, **extra})

    sink = RecordingSink(open_recorder, logged.append, clock)
    member = Member(MemberConfig(3, "tcp://127.0.0.1:1"))
    for _ in range(100):
        sink.input(1, "tick")
        sink.step(1, member.tick())
        clock.now += 1.0
        sink.maybe_flush()
    assert sink.state == "paused" and sink.records_lost >= 100
    assert len(logged) == 1 + int(99 // LOG_EVERY_S) and "No space left" in logged[0]
    full["value"] = False
    clock.now += RETRY_S
    sink.maybe_flush()
    assert sink.state == "on" and opened == [{"records_lost": sink.records_lost}] and "resumed" in logged[-1]
    sink.input(2, "tick")
    sink.close()
    config = [e for e in read_file(chain_files(tmp_path, "m")[-1]).entries if e.topic == "/config"][0]
    assert config.data["records_lost"] == sink.records_lost


@pytest.mark.processes
def test_an_unwritable_log_directory_at_start_pauses_recording_until_it_can_be_written(tmp_path: Path) -> None:
    blocked = tmp_path / "not-a-directory"
    blocked.write_text("a file where the log directory should be")
    with LocalCluster(tmp_path / "work") as cluster:
        (tmp_path / "work").mkdir(exist_ok=True)
        first = cluster.add(3, extra={"__log_dir__": str(blocked / "logs")})
        cluster.add(6, [first])
        cluster.wait_for_leader(3, timeout=90)
        status = wait_until(lambda: (s := first.status())["counters"]["records_lost"] > 0 and s, timeout=30)
        assert status["recording"] == "paused" and status["leader"] == 3
        blocked.unlink()
        blocked.mkdir()
        wait_until(lambda: first.status()["recording"] == "on", timeout=RETRY_S + 30, what="recording to resume")
        assert chain_files(blocked / "logs" / "run", f"m{first.port}")
        log = (tmp_path / "work" / f"member-{first.port}.log").read_text()
        assert "recording paused" in log and "recording resumed" in log


def _tmpfs_unavailable() -> str | None:
    if sys.platform != "linux" or os.geteuid() != 0:
        return "mounting a small tmpfs needs root on Linux"
    return None


@pytest.mark.processes
@pytest.mark.skipif(_tmpfs_unavailable() is not None, reason=_tmpfs_unavailable() or "")
def test_a_full_disk_pauses_recording_the_member_keeps_leading_and_resumes_when_space_returns(
        tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(disk)], check=True, timeout=30)
    try:
        with LocalCluster(tmp_path / "work") as cluster:
            (tmp_path / "work").mkdir(exist_ok=True)
            leader = cluster.add(3, extra={"__log_dir__": str(disk)})
            cluster.add(6, [leader])
            cluster.wait_for_leader(3, timeout=90)
            filler = disk / "filler"
            with open(filler, "wb", buffering=0) as handle:  # take what is left of the disk
                try:
                    while True:
                        handle.write(b"\0" * 4096)
                        handle.flush()
                except OSError as error:
                    assert error.errno == errno.ENOSPC
            wait_until(lambda: (s := leader.status())["recording"] == "paused" and s["counters"]["records_lost"] > 0,
                       timeout=60, what="recording to pause on the full disk, counting what it lost")
            assert leader.process.poll() is None
            cluster.wait_for_leader(3, timeout=30)  # still electing, still answering
            cut = chain_files(disk / "run", f"m{leader.port}")[-1]
            filler.unlink()
            wait_until(lambda: leader.status()["recording"] == "on", timeout=RETRY_S + 30, what="recording to resume")
            assert chain_files(disk / "run", f"m{leader.port}")[-1] != cut
            recovered = tmp_path / "recovered.mcap"
            done = subprocess.run([sys.executable, "-m", "leader_elect", "logs", "recover", str(cut), "--out",
                                   str(recovered)], capture_output=True, text=True, timeout=120)
            assert done.returncode == 0, done.stderr
            assert "recording paused" in (tmp_path / "work" / f"member-{leader.port}.log").read_text()
            assert leader.signal(15) == 0  # a clean stop finishes the resumed file
            replayed = subprocess.run([sys.executable, "-m", "leader_elect", "replay", str(disk / "run"), "--json"],
                                      capture_output=True, text=True, timeout=300)
            report = next(m for m in json.loads(replayed.stdout)["members"] if m["member"] == f"m{leader.port}")
            assert report["match"] and any("recording resumed" in note for note in report["notes"]), report
    finally:
        subprocess.run(["umount", "-l", str(disk)], timeout=30)
        shutil.rmtree(disk, ignore_errors=True)


def _same_values(read: object, meant: object) -> bool:
    """JSON read back is the value meant: floats bit for bit (-0.0 is not 0.0), ints as ints, tuples as arrays."""
    if isinstance(meant, float):
        return type(read) is float and struct.pack("<d", read) == struct.pack("<d", meant)
    if isinstance(meant, (tuple, list)):
        return isinstance(read, list) and len(read) == len(meant) and all(map(_same_values, read, meant))
    if isinstance(meant, dict):
        return isinstance(read, dict) and list(read) == list(meant) and all(
            _same_values(read[key], meant[key]) for key in meant)
    return type(read) is type(meant) and read == meant


def test_the_round_records_read_back_as_the_records_they_encode() -> None:
    """The sink writes /tick, /sent and each received message with msgspec (record/records.py,
    ``encode_round_record``), the rest with ``json``: what the reader and the stdlib read back is the record,
    floats bit for bit (also where the two write a float differently: 1e16 against 1e+16), and a received
    message is the message replay feeds again."""
    import random

    from leader_elect.core.inputs import Receive, read_input
    from leader_elect.core.outputs import Readout, TickRecord
    from leader_elect.core.protocol import Advert, Claim, Estimate, Hello
    from leader_elect.record.reader import decode_json
    from leader_elect.record.records import encoded_received, encoded_sent, encoded_tick, sent_records, tick_record

    rng = random.Random(5)
    edges = [1e16, 1e-05, 1e22, 5e-324, -0.0, 0.0, 1.7976931348623157e308, 0.1, 123456789012345680.0, 2.5e-8]

    def a_float() -> float:
        while True:
            bits = struct.unpack("<d", rng.getrandbits(64).to_bytes(8, "little"))[0]
            if math.isfinite(bits):
                return bits

    for _ in range(300):
        values = [rng.choice([rng.uniform(-1e6, 1e6), rng.random() * 1e-300, 0.0, 3, -0.0, a_float(),
                              rng.choice(edges)]) for _ in range(6)]
        neighbours = tuple((f"tcp://h\u00e9-{i}:{rng.randint(1, 9)}", rng.choice([rng.random(), 2, a_float()]))
                           for i in range(rng.randint(0, 4)))
        tick = TickRecord(rng.randint(0, 2**53), *values, neighbours)
        readout = rng.choice([Readout(None, "electing", False), Readout(7, "stable", True),
                              Readout(2**53, "stable", False)])
        meant = tick_record(9, tick, readout)
        for read in (decode_json(encoded_tick(9, tick, readout)), json.loads(encoded_tick(9, tick, readout))):
            assert _same_values(read, meant), (read, meant)
        estimate = Estimate(3, "tcp://a:1", 4, rng.choice([rng.random(), a_float()]),
                            rng.choice([None, 0.5, a_float()])).fenced(
            rng.choice([0, 4]), rng.choice([(), (Claim(3, 4, 0, 4, 9),)]))
        if rng.random() < 0.3:
            estimate = estimate.relayed()
        sends = [("tcp://b:1", estimate), ("tcp://c\u00e9:1", estimate), ("tcp://b:1", Hello(3, "tcp://a:1", True)),
                 ("tcp://b:1", Advert(3, "tcp://a:1", 3, "x\u00e9"))]
        for record, meant in zip(encoded_sent(2, sends), sent_records(2, sends), strict=True):
            assert _same_values(decode_json(record), meant)
        for message in (estimate, Hello(3, "tcp://a:1", True), Advert(3, "tcp://a:1", 3, "x\u00e9")):
            item = decode_json(encoded_received(message, b"AAEC"))
            assert item["kind"] == "receive" and item["sender_b64"] == "AAEC"
            assert _same_values(item["message"], message.body())
            assert read_input(item) == Receive(message)


def test_the_hand_written_input_records_are_the_encoder_s_bytes() -> None:
    """The sink writes an input's /input item without the encoder (record/records.py, ``encoded_input``)."""
    from leader_elect.core.inputs import LinkLost, Quorum, SetId, Start, Tick
    from leader_elect.record.records import encoded_input
    from leader_elect.record.writer import encode_record

    for value in (Tick(), Tick(5), Tick(2**40), Start(), SetId(7), LinkLost("tcp://h\u00e9:1"), Quorum(3)):
        details = value.details()
        assert encoded_input(value.kind, details) == encode_record({"kind": value.kind, **(details or {})})
    assert encoded_input("tick", {"elapsed": True}) == encode_record({"kind": "tick", "elapsed": True})
