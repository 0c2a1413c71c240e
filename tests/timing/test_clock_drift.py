"""A drifting MCU crystal shows in timing.json as exactly that rate error.

The MCUs are separate machines: each sees session time through its own clock view
(local = offset + session·(1 + drift)), and its firmware loops are released on local time. So
an MCU1 crystal at +100 ppm runs the 50 Hz attitude loop 100 ppm fast against session time,
and an MCU2 crystal at −50 ppm runs its 10 Hz telemetry 50 ppm slow — and the timing report,
built only from the release records, must say so (±1 ppm over a 60 s session on SimClock).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tools.config import load_config
from tools.session import InProcessSession

DURATION_S = 60


@pytest.fixture(scope="module")
def drifting(tmp_path_factory) -> tuple[InProcessSession, dict]:
    out = tmp_path_factory.mktemp("drift")
    s = InProcessSession(load_config(overrides=[
        "session.position_source=\"ideal\"", f"session.duration_s={DURATION_S}",
        "mcu1.clock_drift_ppm=100.0", "mcu2.clock_drift_ppm=-50.0",
        "mcu2.clock_offset_us=2500"]), out)
    s.run()
    return s, json.loads((out / "timing.json").read_text())


def test_mcu1_at_plus_100_ppm_runs_its_attitude_loop_100_ppm_fast(drifting) -> None:
    _, timing = drifting
    task = timing["tasks"]["attitude_loop"]
    mcu1 = timing["computers"]["mcu1"]
    print(f"\nMCU1 +100 ppm: attitude_loop {task['achieved_rate_hz']:.6f} Hz, rate error "
          f"{task['rate_error_ppm']:+.3f} ppm, measured drift {mcu1['measured_drift_ppm']:+.3f}")
    assert task["computer"] == "mcu1"
    assert mcu1["configured_drift_ppm"] == 100.0
    assert mcu1["measured_from"] == "attitude_loop"
    assert task["rate_error_ppm"] == pytest.approx(100.0, abs=1.0)
    assert mcu1["measured_drift_ppm"] == pytest.approx(100.0, abs=1.0)
    assert task["achieved_rate_hz"] == pytest.approx(50.0 * (1 + 100e-6), abs=50e-6)


def test_mcu2_at_minus_50_ppm_runs_its_telemetry_50_ppm_slow(drifting) -> None:
    _, timing = drifting
    task = timing["tasks"]["telemetry"]
    mcu2 = timing["computers"]["mcu2"]
    print(f"\nMCU2 −50 ppm: telemetry {task['achieved_rate_hz']:.7f} Hz, rate error "
          f"{task['rate_error_ppm']:+.3f} ppm, measured drift {mcu2['measured_drift_ppm']:+.3f}")
    assert task["computer"] == "mcu2"
    assert mcu2["configured_drift_ppm"] == -50.0
    assert mcu2["configured_offset_us"] == 2500
    assert mcu2["measured_from"] == "telemetry"
    assert task["rate_error_ppm"] == pytest.approx(-50.0, abs=1.0)
    assert mcu2["measured_drift_ppm"] == pytest.approx(-50.0, abs=1.0)


def test_tasks_on_the_session_clock_keep_the_nominal_rate(drifting) -> None:
    """The drift belongs to the MCUs alone: the plant, the IMU and the sensor do not drift."""
    _, timing = drifting
    for name in ("physics", "imu", "position_source"):
        assert timing["tasks"][name]["rate_error_ppm"] == pytest.approx(0.0, abs=1.0), name


def test_the_drifting_loops_release_on_their_local_deadlines(drifting) -> None:
    """What the MCU firmware sees: every release falls on its own clock's deadline grid, and
    the grid slides against session time by 100 µs per second (6 ms over the minute)."""
    s, _ = drifting
    task = s.sched.tasks["attitude_loop"]
    planned = np.frombuffer(task.records.planned, dtype=np.int64)
    local = np.array([s.vehicle.mcu1_clock.local_us(int(t)) for t in planned])
    k = np.arange(len(planned))
    np.testing.assert_array_equal(local, task.phase_us + k * task.period_us)
    slip = k * task.period_us + task.phase_us - planned  # local deadline − session time
    assert slip[-1] == pytest.approx(DURATION_S * 100, abs=2)  # 6000 µs ahead after 60 s
    assert len(planned) == 3000 + 1  # 60 s · 50 Hz · (1 + 100 ppm): one loop more
