"""Recording, replay, recovery and analysis, on real member processes and real MCAP files."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from leader_elect.ops.local import LocalCluster, wait_until
from leader_elect.record.reader import inputs, member_files, read_file

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "leader_elect", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    """Five members, the leader killed with -9, the rest stopped gracefully: one recorded run for the module."""
    tmp_path = tmp_path_factory.mktemp("recorded")
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring([3, 6, 4, 8, 5])
        cluster.wait_for_leader(3)
        # Enough ticks on record before and after the crash for the checks below.
        wait_until(lambda: all(m.view()["tick"] >= 150 for m in members), timeout=60, what="150 ticks")
        # A resting member records a round every few ticks, and only flushed chunks survive the kill:
        # wait until the file to be cut holds enough rounds, not for a count of ticks alone.
        doomed = tmp_path / "run" / f"m{members[0].port}.0000.mcap"
        wait_until(lambda: len(read_file(doomed).topic("/tick")) > 50, timeout=60, what="50 rounds on disk")
        members[0].signal(signal.SIGKILL)
        cluster.wait_for_leader(4)
        wait_until(lambda: all(m.view()["tick"] >= 300 for m in members[1:]), timeout=60, what="300 ticks")
        for member in members[1:]:
            assert member.signal(signal.SIGTERM) == 0
    return tmp_path / "run", members


def test_recorded_run_replays_and_files_agree(tmp_path: Path, recorded: tuple[Path, list]) -> None:
    run, members = recorded
    chains = member_files(run)
    assert len(chains) == 5
    # Cleanly stopped members: a valid summary and index that the summary-based reader accepts.
    for member in members[1:]:
        with open(run / f"m{member.port}.0000.mcap", "rb") as handle:
            reader = make_reader(handle)
            summary = reader.get_summary()
            assert summary is not None and summary.chunk_indexes
            topics = {c.topic for c in summary.channels.values()}
            assert {"/config", "/input", "/tick", "/sent", "/events", "/control", "/rejects"} <= topics
            assert sum(1 for _ in reader.iter_messages(topics=["/tick"])) > 50
    # What member 6 sent to member 4 is what member 4 received from member 6.
    sender, receiver = members[1], members[2]
    sent = [e.data["body"] for e in read_file(run / f"m{sender.port}.0000.mcap").topic("/sent")
            if receiver.endpoint in e.data["to"] and e.data["type"] == "ESTIMATE"]
    received = [i["message"] for e in read_file(run / f"m{receiver.port}.0000.mcap").topic("/input")
                for i in inputs(e.data)
                if i["kind"] == "receive" and i["message"]["endpoint"] == sender.endpoint and i["type"] == "ESTIMATE"]
    assert len(received) > 50
    assert received == sent[:len(received)]  # in order; the tail may still have been in flight at the stop
    assert len(sent) - len(received) <= 3
    result = cli("replay", str(run), "--json")
    assert result.returncode == 0, result.stdout[-2000:]
    report = json.loads(result.stdout)
    assert report["match"] and all(m["ticks_replayed"] > 50 for m in report["members"])


def test_killed_member_file_is_readable_and_recoverable(tmp_path: Path, recorded: tuple[Path, list]) -> None:
    run, members = recorded
    killed = run / f"m{members[0].port}.0000.mcap"
    read = read_file(killed)
    assert not read.complete and "cut at byte" in read.note
    assert len(read.topic("/tick")) > 50
    counted = read_file(killed, topics=set())  # nothing decoded, yet the last record's time is known
    assert counted.entries == [] and counted.last_log_time == max(e.log_time for e in read.entries)
    with open(killed, "rb") as handle:  # the summary-based reader has nothing to go on
        try:
            summary = make_reader(handle).get_summary()
        except Exception:  # noqa: BLE001 - the library raises various errors on a cut file
            summary = None
        assert summary is None
    out = tmp_path / "recovered.mcap"
    result = cli("logs", "recover", str(killed), "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["messages"] == len(read.entries)
    with open(out, "rb") as handle:
        reader = make_reader(handle)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages()) == len(read.entries)


def test_replay_points_at_an_altered_estimate(tmp_path: Path, recorded: tuple[Path, list]) -> None:
    run, members = recorded
    original = run / f"m{members[2].port}.0000.mcap"
    read = read_file(original)
    ticks = read.topic("/tick")
    target = ticks[len(ticks) // 2]
    altered_dir = tmp_path / "altered"
    altered_dir.mkdir()
    with open(altered_dir / original.name, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start()
        schema_ids = {i: writer.register_schema(s.name, s.encoding, s.data) for i, s in read.schemas.items()}
        channel_ids = {c.topic: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id])
                       for c in read.channels.values()}
        for entry in read.entries:
            data = dict(entry.data)
            if entry is target:
                data["x_after"] = data["x_after"] + 1e-12
            writer.add_message(channel_ids[entry.topic], entry.log_time, json.dumps(data).encode(),
                               entry.publish_time, entry.sequence)
        writer.finish()
    result = cli("replay", str(altered_dir), "--json")
    assert result.returncode == 1
    difference = json.loads(result.stdout)["members"][0]["first_difference"]
    assert difference["tick"] == target.data["tick"] and difference["field"] == "x_after"


def test_analysis_finds_each_scripted_change(tmp_path: Path) -> None:
    out = tmp_path / "s1.mcap"
    result = cli("simulate", str(ROOT / "leader_elect" / "shipped" / "demo.toml"), "--mcap", str(out))
    assert result.returncode == 0, result.stderr
    plot, table = tmp_path / "a.png", tmp_path / "a.csv"
    analysis = cli("analyze", str(out), "--json", "--plot", str(plot), "--csv", str(table))
    assert analysis.returncode == 0, analysis.stderr
    report = json.loads(analysis.stdout)
    # Events of the demo spec at ticks 800, 1800, 2800, 3800: 10 ms each in the simulator's MCAP.
    # A member counts as gone 0.05 s (TICK_SLACK_S) after its last tick, so a leave shows up to 0.06 s late.
    expected = [(0.0, 3), (8.0, 5), (18.0, 2), (28.0, 5), (38.0, 7)]
    assert [c["mstar"] for c in report["changes"]] == [m for _, m in expected]
    assert all(0 <= c["t_s"] - t <= 0.06 for c, (t, _) in zip(report["changes"], expected, strict=True))
    assert all(c["agreed_after_s"] is not None for c in report["changes"])
    assert plot.read_bytes()[:4] == b"\x89PNG" and table.read_text().startswith("t_s,member,x,M,mstar")


def test_no_record_writes_nothing(tmp_path: Path) -> None:
    from leader_elect.ops.ports import free_port

    port = free_port()
    process = subprocess.Popen([sys.executable, "-m", "leader_elect", "member", "--id", "2", "--bind",
                                f"tcp://127.0.0.1:{port}", "--no-record", "--log-dir", str(tmp_path), "--quiet"])
    try:
        from leader_elect.node import client

        wait_until(lambda: client.leader(f"tcp://127.0.0.1:{port}", 0.5), timeout=30)
    finally:
        process.send_signal(signal.SIGTERM)
        assert process.wait(10) == 0
    assert list(tmp_path.iterdir()) == []


def test_files_rotate_by_chunk_count_so_the_in_memory_index_stays_small(tmp_path: Path) -> None:
    from leader_elect.record.writer import Recorder

    recorder = Recorder(tmp_path, "m", "run", {"config": {}}, flush_ms=0, rotate_chunks=4)
    for i in range(10):
        recorder.write("/events", {"input_seq": i, "kind": "leader-changed", "data": {}})
        recorder.maybe_flush()
    recorder.close()
    chain = member_files(tmp_path)["m"]
    assert [p.name for p in chain] == ["m.0000.mcap", "m.0001.mcap", "m.0002.mcap"]
    reads = [read_file(p) for p in chain]
    assert all(r.complete for r in reads)
    assert [e.data["input_seq"] for r in reads for e in r.topic("/events")] == list(range(10))
