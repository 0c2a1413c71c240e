"""ArduPilot's lock-step test: in a lockstep session the flight does not depend on how fast the
host runs.

A 6 s lockstep session (seed 7) is flown three times: as is; with the ground station made
artificially slow (30 ms of extra host time per stereo frame); and with the vehicle process
frozen mid-flight (SIGSTOP for 1 s, then SIGCONT). The ground truth (`truth.csv`), the
vehicle's modem log (`modem.tlog`) and the modelled timing in `timing.json` must be the same
bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from tests.timing.child_procs import child_proc
from tools.two_process import run_two_process

ARGS = ["session.seed=7", "session.duration_s=6"]
HOST_DELAY_MS = 30
PAUSE_S = 1.0


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fingerprint(out: Path) -> dict:
    """What must not change: the flight, the modem traffic, the modelled delays."""
    timing = json.loads((out / "timing.json").read_text())
    return {
        "truth.csv": sha(out / "truth.csv"),
        "modem.tlog": sha(out / "modem.tlog"),
        "links": timing["links"],
        "end_to_end_ms": timing["end_to_end_ms"],
        "releases": {n: t["releases"] for n, t in timing["tasks"].items()},
        "release_error_us": {n: t["release_error_us"] for n, t in timing["tasks"].items()},
    }


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> tuple[dict, dict]:
    out = tmp_path_factory.mktemp("baseline")
    summary = run_two_process("lockstep", out, None, ARGS, gcs="")
    return summary, fingerprint(out)


def vehicle_pid(out: Path, timeout_s: float = 30.0) -> int:
    """The pid of *our* vehicle process for `out` (a child of this test process)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if (entry := child_proc("firmware_sim.cli", out)) is not None:
            return int(entry.name)
        time.sleep(0.02)
    raise AssertionError("the vehicle process did not show up")


def sim_time_reached(out: Path) -> float:
    """The last simulated time the vehicle has flushed to truth.csv (0 before any row)."""
    try:
        lines = (out / "truth.csv").read_text().splitlines()
    except OSError:
        return 0.0
    for line in reversed(lines[1:]):
        try:
            return float(line.split(",", 1)[0])
        except ValueError:
            continue
    return 0.0


def test_a_slow_ground_station_does_not_change_the_flight(baseline, tmp_path) -> None:
    base_summary, base = baseline
    out = tmp_path / "slow"
    t0 = time.monotonic()
    summary = run_two_process("lockstep", out, None, ARGS, gcs="",
                              station_args=["--host-delay-ms", str(HOST_DELAY_MS)])
    wall = time.monotonic() - t0
    gs = json.loads((out / "groundstation.json").read_text())
    print(f"\nslow ground station: {gs['frames']} frames × {HOST_DELAY_MS} ms extra; station "
          f"wall time {gs['wall_time_s']:.2f} s (session {wall:.1f} s), vehicle real-time "
          f"factor {summary['real_time_factor']:.2f} vs {base_summary['real_time_factor']:.2f}")
    # The delay really was there: every frame cost the station at least HOST_DELAY_MS.
    assert gs["frames"] >= 100
    assert gs["wall_time_s"] >= gs["frames"] * HOST_DELAY_MS / 1000
    assert fingerprint(out) == base


def test_a_vehicle_paused_mid_flight_flies_the_same(baseline, tmp_path) -> None:
    _, base = baseline
    out = tmp_path / "paused"
    seen: dict = {}

    def pause() -> None:
        try:
            pid = vehicle_pid(out)
            end = time.monotonic() + 60
            while sim_time_reached(out) < 2.0 and time.monotonic() < end:
                time.sleep(0.01)
            seen["at_s"] = sim_time_reached(out)
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(PAUSE_S / 2)
                stat = Path(f"/proc/{pid}/stat").read_text()
                seen["state"] = stat.rsplit(")", 1)[1].split()[0]  # T = stopped
                seen["frozen_at_s"] = sim_time_reached(out)
                time.sleep(PAUSE_S / 2)
                seen["still_at_s"] = sim_time_reached(out)
            finally:
                os.kill(pid, signal.SIGCONT)
        except BaseException as e:  # reported by the test below
            seen["error"] = repr(e)

    th = threading.Thread(target=pause, daemon=True)
    th.start()
    run_two_process("lockstep", out, None, ARGS, gcs="")
    th.join(10)
    print(f"\npaused vehicle: SIGSTOP at {seen.get('at_s')} s simulated, process state "
          f"{seen.get('state')!r} for {PAUSE_S} s, then SIGCONT")
    assert "error" not in seen, seen.get("error")
    assert seen["state"] == "T"
    assert 1.0 <= seen["at_s"] <= 5.0  # mid-flight, not before or after it
    assert seen["frozen_at_s"] == seen["still_at_s"]  # simulated time stood still
    assert fingerprint(out) == base
