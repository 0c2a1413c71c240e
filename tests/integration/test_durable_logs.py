"""A session killed with SIGKILL leaves readable logs, complete up to its last ≤ 100 ms.

Every log writer of the vehicle (truth.csv, fixes.csv, modem.tlog) is flushed to the OS at
least every 100 ms of session time (the `log_flush` task); the OS page cache survives the
kill of a process, so no fsync is needed for this (docs/durable_logs.md). The tests kill a
running session — a realtime vehicle + ground station pair, and an in-process session — read
what is left with the ordinary readers (pymavlink for the tlog, the cut-tolerant CSV reader of
`tools.logs`), check how close to the kill it reaches, and run `sitl report` on it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import psutil
import pytest
from pymavlink import mavutil

from tools import sitl_cli
from tools.logs import complete_lines, load_csv

ROOT = Path(__file__).resolve().parents[2]
FLUSH_S = 0.1  # the promise: at most this much session time is lost
# Allowance on top of FLUSH_S: a log's sampling period (fixes every 55 ms), the realtime
# scheduler's lateness on a loaded 2-core host, and the test's own poll.
MARGIN_S = 0.3


def poll(cond: Callable[[], object], timeout_s: float, what: str) -> object:
    """Poll `cond` every 20 ms until it returns a true value; fail naming `what`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")


def last_truth_s(path: Path) -> float:
    """Session time of the last complete truth.csv row (0 when none yet)."""
    if not path.exists():
        return 0.0
    with open(path, "rb") as f:
        f.seek(max(0, path.stat().st_size - 4096))
        lines = f.read().split(b"\n")[:-1]  # drop a cut (or empty) last piece
    for line in reversed(lines):
        try:
            return float(line.split(b",", 1)[0])
        except ValueError:
            continue
    return 0.0


def read_logs(out: Path) -> dict[str, float]:
    """Open every log with its ordinary reader; return each one's last session time (s)."""
    truth = load_csv(out / "truth.csv")
    assert truth.size > 100 and (truth["t_s"][1:] > truth["t_s"][:-1]).all()
    fixes = load_csv(out / "fixes.csv", dtype=None, encoding="ascii")
    assert fixes.size > 10
    m = mavutil.mavlink_connection(str(out / "modem.tlog"))
    kinds: dict[str, int] = {}
    bad, last = [], 0.0
    while (msg := m.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            bad.append(msg)
            continue
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        last = msg._timestamp
    # Records are handed to the OS whole, so not even the last one is cut.
    assert bad == [], bad
    assert kinds.get("ATTITUDE", 0) > 10 and kinds.get("HEARTBEAT", 0) > 1, kinds
    return {"truth.csv": float(truth["t_s"][-1]), "fixes.csv": float(fixes["received_s"][-1]),
            "modem.tlog": last}


def check_report(out: Path, capsys) -> None:
    """`sitl report` on the killed directory prints what there is, exit 0, no traceback."""
    capsys.readouterr()
    assert sitl_cli.main(["report", str(out)]) == 0
    text = capsys.readouterr().out
    assert "INCOMPLETE" in text and "truth.csv" in text and "modem.tlog" in text, text


def kill_tree(pids: list[int]) -> None:
    """SIGKILL these processes (started by ours, not our own children: psutil's wait would
    reap those) and wait until they are gone."""
    procs = []
    for pid in pids:
        try:
            procs.append(psutil.Process(pid))
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, psutil.NoSuchProcess):
            pass
    psutil.wait_procs(procs, timeout=20)


def test_a_killed_realtime_session_leaves_its_logs_up_to_the_kill(tmp_path, capsys) -> None:
    out = tmp_path / "killed"
    sup = subprocess.Popen(
        [sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "realtime", "--duration",
         "120", "--no-status", "--gcs", "", "--out", str(out)], cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = out / "vehicle.log"
        epoch_us = int(poll(lambda: (m := re.search(r"session clock zero at host monotonic "
                                                    r"(\d+)", log.read_text()
                                                    if log.exists() else "")) and m.group(1),
                            90, "the vehicle's session clock to start"))
        poll(lambda: last_truth_s(out / "truth.csv") >= 2.0, 60, "2 s of truth.csv")
        children = psutil.Process(sup.pid).children(recursive=True)
        assert len(children) >= 2, children  # vehicle (+ its camera process), ground station
        kill_us = time.monotonic_ns() // 1000
        kill_tree([c.pid for c in children])
        _, err = sup.communicate(timeout=60)
    finally:
        if sup.poll() is None:
            sup.kill()
            sup.wait(timeout=10)
    assert sup.returncode == 1 and "session failed" in err, err
    kill_s = (kill_us - epoch_us) / 1e6
    last = read_logs(out)
    # Shown with -s or on a failure, not in the middle of the progress dots.
    print(f"\nkilled at session {kill_s:.3f} s; last record lags it by "
          + ", ".join(f"{k} {1e3 * (kill_s - v):.0f} ms" for k, v in last.items()))
    for name, t in last.items():
        assert kill_s - FLUSH_S - MARGIN_S <= t <= kill_s + 0.01, (name, t, kill_s)
    assert not (out / "summary.json").exists()
    assert "vehicle: session clock zero" in (out / "vehicle.log").read_text()
    check_report(out, capsys)


def test_a_killed_inprocess_session_leaves_consistent_logs(tmp_path, capsys) -> None:
    """On SimClock the kill time is unknown, but every log is flushed at the same session
    instants: all of them end within one flush period (+ a sampling period) of each other."""
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "inprocess", "--duration",
         "3600", "--set", "session.position_source=\"ideal\"", "--out", str(out)], cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        poll(lambda: last_truth_s(out / "truth.csv") >= 2.0, 60, "2 s of truth.csv")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    last = read_logs(out)
    text, cut = complete_lines(out / "truth.csv")
    assert cut in (0, 1)  # at most one cut line, and the reader dropped it
    spread = max(last.values()) - min(last.values())
    print(f"\nin-process kill: logs end at {last} (spread {1e3 * spread:.0f} ms)")
    assert min(last.values()) >= 1.9
    assert spread <= FLUSH_S + 0.06, last  # + one 55 ms fix period


@pytest.mark.parametrize("cut", [1, 17, 120])
def test_the_csv_reader_drops_only_a_cut_last_line(tmp_path, cut) -> None:
    path = tmp_path / "truth.csv"
    rows = "t_s,x_m,y_m\n" + "".join(f"{i / 100!r},{i}.5,{-i}.25\n" for i in range(50))
    kept = rows[:len(rows) - cut]
    path.write_text(kept)
    d = load_csv(path)
    whole = kept.count("\n") - 1  # the complete rows (the header's newline aside)
    assert d.size == whole
    assert d["t_s"][-1] == pytest.approx((whole - 1) / 100)
