"""Failsafes on SimClock sessions: vision stale (hold, recovery, descent), IMU stale and
implausible (descent, disarm on the ground), modem outage (lost, restored).

Each test injects a fault at a known onset (`[faults]`, `modem.outages_s`), then checks the
event sequence in summary.json `events[]`, the reaction time (event time − onset) against
the configured thresholds, that the aircraft never flips, that without fixes it holds (the
lateral rotors keep only the trim and the tilt compensation: it drifts by centimetres, not
metres), that nothing is NaN, and the recovery. Measured reaction times are
printed (pytest -s) and listed in docs/failsafes.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from tools.config import load_config
from tools.session import InProcessSession

IDEAL = 'session.position_source="ideal"'
WATCHDOG_S = 0.02  # failsafe.watchdog_period_us
FIX_PATH_S = 0.055 + 0.040  # ideal sensor: one frame period + its latency


def fly(tmp_path, *overrides: str) -> tuple[dict, np.ndarray]:
    s = InProcessSession(load_config(overrides=list(overrides)), tmp_path)
    summary = s.run()
    d = np.genfromtxt(tmp_path / "truth.csv", delimiter=",", names=True)
    return summary, d


def events(summary: dict) -> list[tuple[str, float]]:
    return [(e["cause"], e["time_s"]) for e in summary["events"]]


def tilt_deg(d: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.cos(d["theta_rad"]) * np.cos(d["phi_rad"])))


def lateral_pwm(d: np.ndarray, t0: float, t1: float) -> np.ndarray:
    sel = (d["t_s"] >= t0) & (d["t_s"] < t1)
    return np.stack([d[f"pwm{i}_us"][sel] for i in range(5, 9)])


def horizontal_drift(d: np.ndarray, t0: float, t1: float) -> float:
    """The largest horizontal distance from where the aircraft was at t0, over [t0, t1)."""
    sel = (d["t_s"] >= t0) & (d["t_s"] < t1)
    x, y = d["x_m"][sel], d["y_m"][sel]
    return float(np.max(np.hypot(x - x[0], y - y[0])))


def no_nan(d: np.ndarray) -> bool:
    return all(np.all(np.isfinite(d[n])) for n in d.dtype.names)


def test_vision_stale_holds_then_recovers_before_the_descent(tmp_path):
    onset, end = 8.0, 10.0
    s, d = fly(tmp_path, IDEAL, "session.duration_s=13",
               f"faults.camera_blackout_s=[[{onset}, {end}]]")
    ev = events(s)
    assert [c for c, _ in ev] == ["vision_stale", "vision_recovered"]
    stale, recovered = ev[0][1], ev[1][1]
    reaction = stale - onset
    print(f"vision stale: reaction {reaction * 1000:.0f} ms (T = 0.5 s), "
          f"recovery {(recovered - end) * 1000:.0f} ms after fixes resume")
    assert 0.5 - FIX_PATH_S <= reaction <= 0.5 + FIX_PATH_S + WATCHDOG_S
    assert s["events"][0]["detection_latency_s"] == pytest.approx(0.5, abs=WATCHDOG_S)
    assert 0.0 < recovered - end <= FIX_PATH_S + 0.01
    assert horizontal_drift(d, stale, recovered) < 0.1  # held: ~1.5 s without feedback
    hold = (d["t_s"] >= stale) & (d["t_s"] < recovered)
    assert np.ptp(d["z_m"][hold]) < 0.05  # altitude held (accelerometer vertical speed)
    assert tilt_deg(d).max() < 5.0
    assert no_nan(d) and s["armed_at_end"]
    final = d[-1]
    assert abs(final["y_m"] - 1.40) < 0.1 and abs(final["x_m"]) < 0.1  # servoing again


def test_vision_lost_for_T2_descends_and_disarms_on_the_ground(tmp_path):
    onset = 8.0
    s, d = fly(tmp_path, IDEAL, "session.duration_s=17", "failsafe.vision_descend_s=3.0",
               f"faults.camera_blackout_s=[[{onset}, 60.0]]")
    ev = events(s)
    assert [c for c, _ in ev] == ["vision_stale", "vision_lost", "landed"]
    descend = ev[1][1] - onset
    print(f"vision lost: descent {descend:.3f} s after the onset (T2 = 3 s), "
          f"disarmed {ev[2][1] - onset:.2f} s after it")
    assert 3.0 - FIX_PATH_S <= descend <= 3.0 + FIX_PATH_S + WATCHDOG_S
    assert horizontal_drift(d, ev[0][1], 60.0) < 0.5  # held sideways through the descent
    assert d["z_m"][-1] == 0.0 and not s["armed_at_end"]
    assert np.all(lateral_pwm(d, d["t_s"][-1] - 0.1, 60.0) == 1000)  # MCU2 disarmed too
    assert np.all(d["pwm1_us"][-10:] == 1000)
    assert d["vz_m_s"].min() > -0.6  # a controlled descent, not a fall
    assert tilt_deg(d).max() < 5.0 and no_nan(d)


@pytest.mark.parametrize("fault", ["dropout", "implausible"])
def test_imu_failure_descends_and_disarms_on_the_ground(tmp_path, fault):
    onset = 8.0
    extra = ["imu.gyro_range_dps=4000.0"] if fault == "implausible" else []
    s, d = fly(tmp_path, IDEAL, "session.duration_s=13", *extra,
               f"faults.imu_{fault}_s=[[{onset}, 60.0]]")
    ev = events(s)
    cause = "imu_stale" if fault == "dropout" else "imu_implausible"
    assert [c for c, _ in ev] == [cause, "landed"]
    reaction = ev[0][1] - onset
    print(f"IMU {fault}: reaction {reaction * 1000:.0f} ms (T_imu = 0.1 s), "
          f"disarmed {ev[1][1] - onset:.2f} s after the onset")
    # The last valid frame was sampled up to one IMU period (20 ms) before the onset; then
    # T_imu, plus up to one 50 Hz loop period.
    assert 0.1 - 0.02 <= reaction <= 0.1 + 0.02 + 0.005
    if fault == "implausible":
        assert s["counters"]["imu_implausible"] > 0
    assert d["z_m"][-1] == 0.0 and not s["armed_at_end"]
    assert np.all(lateral_pwm(d, d["t_s"][-1] - 0.1, 60.0) == 1000)  # MCU2 disarmed too
    assert d["vz_m_s"].min() > -1.0
    assert tilt_deg(d).max() < 15.0 and no_nan(d)


def test_modem_outage_fails_safe_and_recovers(tmp_path):
    onset, end = 8.0, 10.0
    s, d = fly(tmp_path, "session.duration_s=12.5", f"modem.outages_s=[[{onset}, {end}]]")
    ev = dict(events(s))
    assert [e["cause"] for e in s["events"]][:2] == ["vision_stale", "modem_lost"]
    assert set(ev) == {"vision_stale", "modem_lost", "modem_restored", "vision_recovered"}
    r = {k: t - (onset if k in ("vision_stale", "modem_lost") else end) for k, t in ev.items()}
    print("modem outage: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in r.items()))
    # The last uplink before the outage left up to one frame (55 ms) before it and arrives
    # after the vision and modem latency (~40 ms).
    assert 0.5 - 0.06 <= r["vision_stale"] <= 0.5 + FIX_PATH_S + WATCHDOG_S
    assert 1.5 - 0.06 <= r["modem_lost"] <= 1.5 + FIX_PATH_S + WATCHDOG_S
    assert 0.0 < r["modem_restored"] <= 0.1 and 0.0 < r["vision_recovered"] <= 0.1
    assert s["links"]["modem_up"]["lost"] > 0
    assert horizontal_drift(d, ev["vision_stale"], ev["vision_recovered"]) < 0.1
    assert tilt_deg(d).max() < 5.0 and no_nan(d) and s["armed_at_end"]


def test_a_camera_blackout_from_10_s_drifts_under_a_third_of_a_metre_in_5_s(tmp_path):
    """Issue 11's hold: 5 s without vision (the default stereo path), drift ≤ 0.3 m — the
    trims and MCU1's attitude estimate are good enough to hold without position feedback."""
    s, d = fly(tmp_path, "session.duration_s=16", "faults.camera_blackout_s=[[10.0, 16.0]]")
    sel = (d["t_s"] >= 10.0) & (d["t_s"] < 15.0)
    p = np.column_stack([d["x_m"][sel], d["y_m"][sel], d["z_m"][sel]])
    drift = float(np.max(np.linalg.norm(p - p[0], axis=1)))
    print(f"blackout from 10 s: drift {drift * 1000:.0f} mm in 5 s")
    assert drift <= 0.3
    assert [e["cause"] for e in s["events"]] == ["vision_stale", "vision_lost"]


def test_no_fault_no_event(tmp_path):
    s, _ = fly(tmp_path, IDEAL, "session.duration_s=6")
    assert s["events"] == [] and s["armed_at_end"]
