"""MCU2's latency-aware position filter (`firmware_sim.mcu2.position_estimator`) on its own.

Tracks are generated here from closed-form kinematics (p = p0 + v t + ½ a t²) with seeded
Gaussian noise; the checks use the filter's own covariance (3σ) for its bounds, the
hand-computed ½ a t² for the prediction over a fix's latency, and one predict/update step
written out as the textbook Kalman filter in numpy (not filterpy) for the step itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.mcu2.command_history import CommandHistory
from firmware_sim.mcu2.position_estimator import LatencyAwarePositionFilter

PERIOD_US = 55_000  # one fix per camera frame
SIGMA = 0.005  # m, the fixes' noise (Mcu2Params.measurement_noise_m)
Q_ACC = 0.3  # m/s², the filter's white-acceleration σ (Mcu2Params.accel_noise_m_s2)
Q_BIAS = 0.02  # m/s² per √s, the bias random walk


def track(n: int, p0, v, a=(0.0, 0.0, 0.0), seed: int = 1):
    """n fixes every PERIOD_US of p0 + v t + ½ a t² with σ = SIGMA noise: (t_us, truth, fix)."""
    rng = np.random.default_rng(seed)
    p0, v, a = (np.asarray(x, dtype=float) for x in (p0, v, a))
    out = []
    for k in range(n):
        t_us = 1_000_000 + k * PERIOD_US
        t = (t_us - 1_000_000) * 1e-6
        truth = p0 + v * t + 0.5 * a * t * t
        out.append((t_us, truth, truth + rng.normal(0.0, SIGMA, 3)))
    return out


def test_a_constant_velocity_track_converges_within_three_sigma_of_its_covariance() -> None:
    f = LatencyAwarePositionFilter(Q_ACC, SIGMA, CommandHistory(), Q_BIAS)
    v = np.array([0.2, -0.1, 0.05])
    fixes = track(200, (0.5, -0.3, 1.0), v)  # 11 s
    outside = 0
    for k, (t_us, truth, fix) in enumerate(fixes):
        assert f.update(t_us, tuple(fix))
        if k < 40:
            continue  # from P0 = 1 m², 1 (m/s)²: give it 2 s
        P = f.kf.P
        err_p = f.kf.x[:3] - truth
        err_v = f.kf.x[3:6] - v
        outside += int(np.any(np.abs(err_p) > 3 * np.sqrt(np.diag(P)[:3])))
        outside += int(np.any(np.abs(err_v) > 3 * np.sqrt(np.diag(P)[3:6])))
    # 6 axes × 160 steps at 3σ: ~0.3 % each would be out if the covariance is honest.
    assert outside <= 8
    est = f.estimate_at(fixes[-1][0])
    assert np.allclose(est.position, fixes[-1][1], atol=3 * SIGMA)
    assert np.allclose(est.velocity, v, atol=0.03)
    # The filter's σ of position is below one fix's (it averages them).
    assert np.all(np.sqrt(np.diag(f.kf.P)[:3]) < SIGMA)
    assert f.fixes == 200 and f.rejected_old == 0


def test_a_commanded_acceleration_is_predicted_over_the_latency_as_half_a_t_squared() -> None:
    commands = CommandHistory(lag_us=0)
    f = LatencyAwarePositionFilter(Q_ACC, SIGMA, commands, Q_BIAS)
    f.update(1_000_000, (0.1, 0.2, 1.0))  # the first fix: the state, at rest
    commands.set(1_000_000, (0.4, -0.2, 0.1))
    est = f.estimate_at(1_060_000)  # the fix is 60 ms old when it arrives
    L = 0.06
    assert est.position == pytest.approx((0.1 + 0.5 * 0.4 * L**2, 0.2 - 0.5 * 0.2 * L**2,
                                          1.0 + 0.5 * 0.1 * L**2), abs=1e-12)
    assert est.velocity == pytest.approx((0.4 * L, -0.2 * L, 0.1 * L), abs=1e-12)


def test_a_command_changing_inside_the_window_is_integrated_segment_by_segment() -> None:
    commands = CommandHistory(lag_us=10_000)  # the rotors' lag as a dead time
    f = LatencyAwarePositionFilter(Q_ACC, SIGMA, commands, Q_BIAS)
    f.update(2_000_000, (0.0, 0.0, 1.0))
    commands.set(1_990_000, (1.0, 0.0, 0.0))  # in effect from 2.000 s
    commands.set(2_020_000, (-0.5, 0.0, 0.0))  # in effect from 2.030 s
    est = f.estimate_at(2_070_000)
    d1, d2 = 0.030, 0.040  # 30 ms at +1, then 40 ms at −0.5
    dv = 1.0 * d1 - 0.5 * d2
    dp = 0.5 * 1.0 * d1**2 + 1.0 * d1 * d2 - 0.5 * 0.5 * d2**2
    assert est.velocity[0] == pytest.approx(dv, abs=1e-12)
    assert est.position[0] == pytest.approx(dp, abs=1e-12)


def test_the_acceleration_bias_absorbs_a_constant_mismatch_of_the_commands() -> None:
    commands = CommandHistory(lag_us=0)
    f = LatencyAwarePositionFilter(Q_ACC, SIGMA, commands, Q_BIAS)
    commanded = (0.3, 0.0, -0.1)
    actual = (0.5, 0.0, -0.1)  # the airframe does 0.2 m/s² more in x than asked
    commands.set(0, commanded)
    for t_us, _, fix in track(300, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), actual, seed=3):
        f.update(t_us, tuple(fix))
    bias = np.array(f.acceleration_bias)
    sd = np.sqrt(np.diag(f.kf.P)[6:9])
    assert np.all(np.abs(bias - (0.2, 0.0, 0.0)) <= 3 * sd)
    assert sd[0] < 0.05  # and it is known well enough to matter (16 s of fixes)


def test_a_fix_older_than_the_filter_is_counted_and_not_used() -> None:
    f = LatencyAwarePositionFilter(Q_ACC, SIGMA, CommandHistory(), Q_BIAS)
    assert f.update(1_000_000, (0.0, 0.0, 1.0))
    assert f.update(1_055_000, (0.01, 0.0, 1.0))
    x = f.kf.x.copy()
    assert not f.update(1_050_000, (5.0, 5.0, 5.0))  # reordered by the link
    assert f.rejected_old == 1 and np.array_equal(f.kf.x, x)


def _textbook_step(x: np.ndarray, P: np.ndarray, dt: float, u: np.ndarray, z: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """One step of the linear Kalman filter on x = (p, v, b) per axis, written out:
    p⁺ = p + v dt + ½ (u + b) dt², v⁺ = v + (u + b) dt, b⁺ = b; white acceleration noise
    entering as u does (Q = G Gᵀ q², G = [½dt² I; dt I; 0]) plus the bias walk q_b² dt;
    update with H = [I 0 0], R = σ² I, covariance in Joseph form."""
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    h = 0.5 * dt * dt
    F = np.block([[I3, dt * I3, h * I3], [Z3, I3, dt * I3], [Z3, Z3, I3]])
    G = np.vstack([h * I3, dt * I3, Z3])
    Q = G @ G.T * Q_ACC**2 + np.block([[np.zeros((6, 6)), np.zeros((6, 3))],
                                       [np.zeros((3, 6)), Q_BIAS**2 * dt * I3]])
    H = np.hstack([I3, Z3, Z3])
    R = SIGMA**2 * I3
    x_pred = F @ x + G @ u
    P_pred = F @ P @ F.T + Q
    S = H @ P_pred @ H.T + R
    K = P_pred @ H.T @ np.linalg.inv(S)
    x_new = x_pred + K @ (z - H @ x_pred)
    A = np.eye(9) - K @ H
    return x_new, A @ P_pred @ A.T + K @ R @ K.T


def test_one_predict_update_step_matches_a_textbook_kalman_step() -> None:
    f = LatencyAwarePositionFilter(Q_ACC, SIGMA, None, Q_BIAS)
    u = np.array([0.3, -0.1, 0.05])
    fixes = track(6, (0.2, 0.1, 1.0), (0.1, 0.0, -0.05), u, seed=7)
    for t_us, _, fix in fixes[:5]:
        f.update(t_us, tuple(fix), accel_cmd=tuple(u))
    x0, P0 = f.kf.x.copy(), f.kf.P.copy()
    t_us, _, fix = fixes[5]
    f.update(t_us, tuple(fix), accel_cmd=tuple(u))
    x1, P1 = _textbook_step(x0, P0, PERIOD_US * 1e-6, u, fix)
    assert np.allclose(f.kf.x, x1, rtol=0, atol=1e-12)
    assert np.allclose(f.kf.P, P1, rtol=1e-9, atol=1e-15)
    # The very first fix starts the state at it, at rest, with no bias.
    g = LatencyAwarePositionFilter(Q_ACC, SIGMA, None, Q_BIAS)
    g.update(5, (1.0, 2.0, 3.0))
    assert g.kf.x.tolist() == [1.0, 2.0, 3.0, 0, 0, 0, 0, 0, 0]
