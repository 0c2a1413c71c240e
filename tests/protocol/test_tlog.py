"""tlog files: readable by pymavlink's own reader and tools, stamps preserved, crash-safe."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from protocol import mavlink_mapping as mm
from protocol.records import AttitudeEstimate, ImuSample
from protocol.telemetry_records import Heartbeat, MotorOutputs
from protocol.tlog import TlogReader, TlogWriter

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _restore_mavutil_globals(monkeypatch: pytest.MonkeyPatch):
    """mavutil switches its global dialect and sets MAVLINK20 when it meets a v2 log; undo it
    so other tests see the process as they left it."""
    monkeypatch.setattr(mavutil, "mavlink", mavutil.mavlink)
    monkeypatch.setattr(mavutil, "current_dialect", mavutil.current_dialect)
    original = os.environ.get("MAVLINK20")
    monkeypatch.setenv("MAVLINK20", original or "1")  # records the original for teardown
    if original is None:
        monkeypatch.delenv("MAVLINK20")  # the test starts as the process did
    yield


def packed_messages(n: int) -> list[tuple[int, bytes, str]]:
    """(stamp µs, frame, type) for a 50 Hz mix of downlink messages."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for i in range(n):
        t = i * 20_000 + 3  # odd stamps: low bits must survive
        kind = i % 4
        if kind == 0:
            msg = mm.heartbeat_to_msg(Heartbeat("octorotor", armed=True))
        elif kind == 1:
            msg = mm.attitude_to_msg(AttitudeEstimate(t, (0.1, 0.02, -0.03), (0.0, 0.0, 0.0)))
        elif kind == 2:
            msg = mm.imu_to_msg(ImuSample(t, (0.0, 0.0, 0.1), (0.0, 0.0, 9.81), (0.2, 0, 0.4)))
        else:
            msg = mm.motor_outputs_to_msg(MotorOutputs(t, (1500,) * 8))
        frame = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        out.append((t, frame, msg.get_type()))
    return out


def write_log(path: Path, records: list[tuple[int, bytes, str]], **kw: object) -> None:
    with TlogWriter(path, **kw) as w:  # type: ignore[arg-type]
        for t, frame, _ in records:
            w.write(t, frame)


def read_with_mavutil(path: Path) -> list:
    """Every message pymavlink's tlog reader yields (BAD_DATA included, so we can count it)."""
    conn = mavutil.mavlink_connection(str(path))
    msgs = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        msgs.append(m)
    conn.close()
    return msgs


@pytest.mark.parametrize("epoch_offset_us", [0, 1_700_000_000_000_000])
def test_pymavlink_reads_every_message_with_its_stamp(tmp_path: Path, epoch_offset_us: int) -> None:
    records = packed_messages(200)
    path = tmp_path / "downlink.tlog"
    write_log(path, records, epoch_offset_us=epoch_offset_us)
    msgs = read_with_mavutil(path)
    assert [m.get_type() for m in msgs] == [r[2] for r in records]  # zero BAD_DATA
    for m, (t, frame, _) in zip(msgs, records, strict=True):
        assert round(m._timestamp * 1e6) == t + epoch_offset_us
        assert bytes(m.get_msgbuf()) == frame


def test_own_reader_returns_records_and_messages(tmp_path: Path) -> None:
    records = packed_messages(50)
    path = tmp_path / "x.tlog"
    write_log(path, records)
    reader = TlogReader(path)
    assert list(reader.records()) == [(t, f) for t, f, _ in records]
    assert reader.unread_bytes == 0
    decoded = list(reader)
    assert [m.get_type() for _, m in decoded] == [r[2] for r in records]
    assert reader.bad_frames == 0


def test_mavlogdump_tool_reads_the_log(tmp_path: Path) -> None:
    tool = Path(sys.executable).parent / "mavlogdump.py"
    if not tool.exists():
        pytest.skip("mavlogdump.py not installed next to the interpreter")
    path = tmp_path / "dump.tlog"
    write_log(path, packed_messages(40))
    out = subprocess.run(
        [sys.executable, str(tool), "--types", "HEARTBEAT,ATTITUDE", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert out.count("HEARTBEAT {") == 10 and out.count("ATTITUDE {") == 10


def test_writer_flushes_by_stamp_time(tmp_path: Path) -> None:
    path = tmp_path / "flush.tlog"
    frame = packed_messages(1)[0][1]
    record = 8 + len(frame)
    w = TlogWriter(path, flush_interval_us=100_000)
    for k in range(10):  # 0..90 ms: still buffered
        w.write(k * 10_000, frame)
    assert path.stat().st_size == 0
    w.write(100_000, frame)  # 100 ms of stamps after the last flush: all on disk
    assert path.stat().st_size == 11 * record
    w.write(110_000, frame)
    assert path.stat().st_size == 11 * record
    w.close()
    assert path.stat().st_size == 12 * record


def test_flush_every_write_mode_and_append(tmp_path: Path) -> None:
    path = tmp_path / "each.tlog"
    frame = packed_messages(1)[0][1]
    w = TlogWriter(path, flush_interval_us=0)
    w.write(1, frame)
    assert path.stat().st_size == 8 + len(frame)
    w.close()
    with TlogWriter(path, append=True) as w2:
        w2.write(2, frame)
    assert [t for t, _ in TlogReader(path).records()] == [1, 2]


def test_a_killed_writer_leaves_a_readable_log(tmp_path: Path) -> None:
    path = tmp_path / "killed.tlog"
    script = textwrap.dedent(
        f"""
        import os, signal
        from pymavlink.dialects.v20 import common as mavlink2
        from protocol.tlog import TlogWriter
        mav = mavlink2.MAVLink(None, 1, 1)
        w = TlogWriter({str(path)!r})
        for i in range(1000):
            msg = mavlink2.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
            w.write(i * 10_000, bytes(msg.pack(mav)))
            mav.seq = (mav.seq + 1) % 256
        os.kill(os.getpid(), signal.SIGKILL)  # no close(), no atexit, no buffers flushed
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script],
        cwd=REPO,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert proc.returncode == -signal.SIGKILL
    reader = TlogReader(path)
    stamps = [t for t, _ in reader.records()]
    assert reader.unread_bytes == 0  # ends on a record boundary
    assert stamps == [i * 10_000 for i in range(len(stamps))]
    assert len(stamps) >= 1000 - 10  # at most 100 ms of stamps (10 records) lost
    msgs = read_with_mavutil(path)
    assert len(msgs) == len(stamps) and all(m.get_type() == "ATTITUDE" for m in msgs)


def test_truncated_tail_is_reported_not_misread(tmp_path: Path) -> None:
    path = tmp_path / "cut.tlog"
    records = packed_messages(5)
    write_log(path, records)
    data = path.read_bytes()
    path.write_bytes(data[:-7])
    reader = TlogReader(path)
    assert len(list(reader.records())) == 4
    assert reader.unread_bytes == 8 + len(records[-1][1]) - 7


def test_write_message_refuses_an_unpacked_message(tmp_path: Path) -> None:
    with TlogWriter(tmp_path / "y.tlog") as w:
        with pytest.raises(ValueError, match="packed"):
            w.write_message(0, mavlink2.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3))
        with pytest.raises(ValueError, match="stamp"):
            w.write(-1, b"\xfd")
