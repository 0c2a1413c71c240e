"""SIGINT, SIGTERM and SIGKILL end a session cleanly: no process of it survives, the directory
is readable, and summary.json says how the session ended and the time it reached.

Each test starts the real command line, waits (polling, generous timeouts: a loaded 2-core
host) until the session flies, sends the signal, then polls for every process of the session
— found through /proc before the signal — to be gone. The time they took is printed; the
bound asserted is the acceptance's 2 s plus headroom for a loaded host.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 120.0  # a realtime session's start-up on a busy host
GONE_BOUND_S = 10.0  # every process of the session gone (acceptance: 2 s, on a quiet host)


def _truth_rows(out: Path) -> int:
    try:
        return (out / "truth.csv").read_bytes().count(b"\n") - 1
    except OSError:
        return 0


def _start(args: list[str], out: Path, module: str = "tools.sitl_cli") -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_flying(p: subprocess.Popen, out: Path, rows: int = 100) -> None:
    """Until truth.csv holds `rows` rows (1 s of flight) — the session is under way."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while _truth_rows(out) < rows:
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, "the session did not start"
        time.sleep(0.1)


def _session_procs(pid: int) -> list[psutil.Process]:
    return psutil.Process(pid).children(recursive=True)


def _alive(procs: list[psutil.Process]) -> list[psutil.Process]:
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def _wait_gone(procs: list[psutil.Process], t0: float) -> float:
    """Seconds from `t0` until none of `procs` runs; fails after GONE_BOUND_S."""
    while _alive(procs):
        if time.monotonic() - t0 > GONE_BOUND_S:
            left = _alive(procs)
            for p in left:  # never leave them behind, even when the test fails
                p.kill()
            pytest.fail(f"still running {GONE_BOUND_S} s after the signal: {left}")
        time.sleep(0.02)
    return time.monotonic() - t0


def _no_traceback(*texts: str) -> None:
    for text in texts:
        assert "Traceback" not in text, text


def _logs(out: Path) -> str:
    return "".join(p.read_text(errors="replace") for p in out.glob("*.log"))


@pytest.mark.parametrize(("mode", "sig"), [("realtime", signal.SIGINT),
                                           ("lockstep", signal.SIGTERM),
                                           ("inprocess", signal.SIGINT)])
def test_a_signal_to_sitl_ends_the_whole_session_cleanly(tmp_path, mode, sig):
    out = tmp_path / "s"
    p = _start(["run", "--mode", mode, "--duration", "600", "--out", str(out),
                "--no-status", "--gcs", ""], out)
    try:
        _wait_flying(p, out)
        procs = _session_procs(p.pid)
        t0 = time.monotonic()
        p.send_signal(sig)
        stdout, stderr = p.communicate(timeout=60)
        gone = _wait_gone(procs, t0)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    print(f"\n{mode} {signal.Signals(sig).name}: sitl exited {p.returncode} and its "
          f"{len(procs)} processes were gone {gone:.2f} s after the signal")
    assert p.returncode == 128 + sig
    assert gone < GONE_BOUND_S
    _no_traceback(stdout, stderr, _logs(out))
    lines = [ln for ln in stderr.splitlines() if "signing is OFF" not in ln]
    assert len(lines) == 1 and "interrupted" in lines[0], stderr  # one line, saying so
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "interrupted" and s["interrupted_by"] == signal.Signals(sig).name
    assert 1.0 <= s["sim_time_s"] < 600 and s["planned_duration_s"] == 600
    if mode != "inprocess":
        assert s["groundstation"]["frames"] > 0
    # The directory is a session directory `sitl report` reads, with no traceback.
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "report", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "INTERRUPTED" in r.stdout
    _no_traceback(r.stdout, r.stderr)


def test_sigkill_of_sitl_leaves_no_orphan_and_a_readable_directory(tmp_path):
    """The children notice their supervisor's death (PR_SET_PDEATHSIG) and end their sides
    as for a SIGTERM: the vehicle's summary says why."""
    out = tmp_path / "k"
    p = _start(["run", "--mode", "realtime", "--duration", "600", "--out", str(out),
                "--no-status", "--gcs", ""], out)
    try:
        _wait_flying(p, out)
        procs = _session_procs(p.pid)
        assert len(procs) >= 3, procs  # vehicle, its camera process, ground station
        t0 = time.monotonic()
        p.kill()
        p.wait(timeout=10)
        gone = _wait_gone(procs, t0)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    print(f"\nSIGKILL of sitl: its {len(procs)} processes were gone {gone:.2f} s later")
    assert gone < GONE_BOUND_S
    _no_traceback(_logs(out))
    s = json.loads((out / "summary.json").read_text())  # written by the vehicle itself
    assert s["ended"] == "interrupted"
    assert s["interrupted_by"] == "SIGTERM (its supervisor died)"
    assert s["sim_time_s"] >= 1.0
    gs = json.loads((out / "groundstation.json").read_text())  # the station's, too
    assert gs["frames"] > 0
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "report", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "Traceback" not in r.stdout + r.stderr, r.stderr


def test_a_signal_to_one_child_ends_the_session(tmp_path):
    """SIGTERM to the vehicle process alone (`firmware-sim`): it ends its side cleanly
    (exit 143, its summary written), and `sitl` stops the station and says so."""
    out = tmp_path / "c"
    p = _start(["run", "--mode", "realtime", "--duration", "600", "--out", str(out),
                "--no-status", "--gcs", ""], out)
    try:
        _wait_flying(p, out)
        procs = _session_procs(p.pid)
        vehicle = next(c for c in procs if "firmware_sim.cli" in " ".join(c.cmdline()))
        t0 = time.monotonic()
        vehicle.send_signal(signal.SIGTERM)
        stdout, stderr = p.communicate(timeout=60)
        gone = _wait_gone(procs, t0)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 143 and gone < GONE_BOUND_S
    assert "vehicle process was interrupted" in stderr
    _no_traceback(stdout, stderr, _logs(out))
    assert "realtime session interrupted (SIGTERM)" in (out / "vehicle.log").read_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "interrupted" and s["sim_time_s"] >= 1.0


def test_groundstation_run_alone_stops_cleanly_on_sigterm(tmp_path):
    """`groundstation run` on recorded pairs (no vehicle): SIGTERM → its report is written
    with "ended": "interrupted", exit 143, no traceback."""
    pairs = tmp_path / "pairs"
    r = subprocess.run([sys.executable, "-m", "tools.render_sample", "--out", str(pairs)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    (pairs / "left.png").rename(pairs / "left_000.png")
    (pairs / "right.png").rename(pairs / "right_000.png")
    for k in range(1, 200):  # 11 s of pairs at 55 ms: it cannot end on its own first
        for side in ("left", "right"):
            os.link(pairs / f"{side}_000.png", pairs / f"{side}_{k:03d}.png")
    out = tmp_path / "gs"
    p = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "run", "--calibration",
                          str(pairs / "calibration.yaml"), "--pairs", str(pairs), "--modem",
                          "udpout:127.0.0.1:9", "--gcs", "", "--out", str(out)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (out / "status.json").exists() or json.loads(
                (out / "status.json").read_text() or "{}").get("frames", 0) < 5:
            assert p.poll() is None, p.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.1)
        p.send_signal(signal.SIGTERM)
        stdout, stderr = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 143
    _no_traceback(stdout, stderr)
    gs = json.loads((out / "groundstation.json").read_text())
    assert gs["ended"] == "interrupted" and gs["interrupted_by"] == "SIGTERM"
    assert 5 <= gs["frames"] < 200 and gs["located"] == gs["frames"]
    assert gs["fixes_unsynced"] == gs["located"]  # nobody answered TIMESYNC: none went up
