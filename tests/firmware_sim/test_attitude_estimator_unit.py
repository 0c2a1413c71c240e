"""One step of MCU1's attitude filter (`firmware_sim.mcu1.attitude_estimator`) against the same
step written out here as a textbook linear Kalman filter in numpy — `test_attitude_estimator.py`
checks it against known motions over many samples; this checks a single predict/update.

State x = (ψ, θ, φ, β_p, β_q, β_r). Prediction over dt (section V's kinematics,
η̇ = W_η⁻¹ (Ω_meas − β), with W_η⁻¹ at the state's θ, φ):

    W_η⁻¹ = [[0, sφ/cθ, cφ/cθ], [0, cφ, −sφ], [1, sφ tθ, cφ tθ]]
    x⁻ = F x + B Ω_meas,   F = [[I, −dt W_η⁻¹], [0, I]],   B = [[dt W_η⁻¹], [0]]
    P⁻ = F P Fᵀ + Q,       Q = diag(3 σ_g² dt² ×3, σ_β² dt ×3)

Measurement z = (ψ_mag, θ_acc, φ_acc): θ = atan2(−f_x, √(f_y² + f_z²)), φ = atan2(f_y, f_z)
from the specific force; ψ from the field de-rotated by the *predicted* tilt,
h_x = cθ m_x + sθ sφ m_y + sθ cφ m_z, h_y = cφ m_y − sφ m_z, ψ = atan2(−h_y, h_x) (eq. 24).
R = diag(σ_ψ², σ_t², σ_t²), σ_t ×10 when |f − R̂ᵀ g e_z| exceeds the gate. Update with
H = [I 0], the yaw residual wrapped to (−π, π], the covariance in Joseph form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.mcu1.attitude_estimator import AttitudeEstimator, AttitudeEstimatorParams
from protocol.records import ImuSample

G = 9.80665
FIELD = (0.25, 0.0, -0.40)  # scenario frame, gauss; field yaw 0
P = AttitudeEstimatorParams()


def _R(psi: float, theta: float, phi: float) -> np.ndarray:
    """Body → scenario, eq. (24), written out."""
    cps, sps, cth, sth, cph, sph = (math.cos(psi), math.sin(psi), math.cos(theta),
                                    math.sin(theta), math.cos(phi), math.sin(phi))
    return np.array([[cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
                     [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
                     [-sth, cth * sph, cth * cph]])


def _sample(t_us: int, euler, gyro) -> ImuSample:
    R = _R(*euler)
    f = R.T @ np.array([0.0, 0.0, G])
    m = R.T @ np.array(FIELD)
    return ImuSample(t_us, tuple(gyro), tuple(f.tolist()), tuple(m.tolist()))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _textbook(x: np.ndarray, Pm: np.ndarray, dt: float, s: ImuSample
              ) -> tuple[np.ndarray, np.ndarray, bool]:
    """The step of the module notes; returns (x⁺, P⁺, gated)."""
    _, th, ph = x[:3]
    Winv = np.array([[0.0, math.sin(ph) / math.cos(th), math.cos(ph) / math.cos(th)],
                     [0.0, math.cos(ph), -math.sin(ph)],
                     [1.0, math.sin(ph) * math.tan(th), math.cos(ph) * math.tan(th)]])
    F = np.eye(6)
    F[:3, 3:] = -dt * Winv
    B = np.vstack([dt * Winv, np.zeros((3, 3))])
    gq, bq = P.gyro_noise_rad_s**2 * dt * dt, P.bias_walk_rad_s2**2 * dt
    Q = np.diag([3 * gq] * 3 + [bq] * 3)
    xp = F @ x + B @ np.array(s.gyro_rad_s)
    Pp = F @ Pm @ F.T + Q
    psi_p, th_p, ph_p = xp[:3]
    fx, fy, fz = s.accel_m_s2
    theta_m = math.atan2(-fx, math.hypot(fy, fz))
    phi_m = math.atan2(fy, fz)
    mx, my, mz = s.mag_gauss
    hx = (math.cos(th_p) * mx + math.sin(th_p) * math.sin(ph_p) * my
          + math.sin(th_p) * math.cos(ph_p) * mz)
    hy = math.cos(ph_p) * my - math.sin(ph_p) * mz
    psi_m = math.atan2(-hy, hx)
    f_hat = _R(psi_p, th_p, ph_p).T @ np.array([0.0, 0.0, G])
    gated = float(np.linalg.norm(np.array(s.accel_m_s2) - f_hat)) > P.accel_gate_m_s2
    tn = P.tilt_noise_rad * (10.0 if gated else 1.0)
    R = np.diag([P.yaw_noise_rad**2, tn**2, tn**2])
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    y = np.array([_wrap(psi_m - psi_p), theta_m - th_p, phi_m - ph_p])
    S = H @ Pp @ H.T + R
    K = Pp @ H.T @ np.linalg.inv(S)
    xn = xp + K @ y
    xn[0] = _wrap(xn[0])
    A = np.eye(6) - K @ H
    return xn, A @ Pp @ A.T + K @ R @ K.T, gated


def _started(euler, bias, t_us: int = 0) -> AttitudeEstimator:
    """A filter aligned on 50 samples at rest at `euler` with gyro bias `bias`, the last
    one 20 ms before `t_us`."""
    est = AttitudeEstimator(P, G, 0.0)
    est.align([_sample(t_us - (50 - k) * 20_000, euler, bias) for k in range(50)])
    return est


@pytest.mark.parametrize("truth, gated", [
    ((0.10, 0.023, -0.012), False),  # 3 mrad from the estimate: inside the 0.2 m/s² gate
    ((0.10, 0.07, -0.05), True),  # 50 mrad: the accelerometer is trusted ×10 less
])
def test_one_step_matches_the_textbook_kalman_step(truth, gated) -> None:
    bias = (0.004, -0.006, 0.003)
    est = _started((0.1, 0.02, -0.01), bias)
    x0, P0 = est.kf.x.copy(), est.kf.P.copy()
    gyro = (0.05 + bias[0], -0.03 + bias[1], 0.02 + bias[2])
    s = _sample(0, truth, gyro)  # 20 ms after the last alignment sample
    est.update(s)
    x1, P1, was_gated = _textbook(x0, P0, 0.02, s)
    assert was_gated == gated and est.gated == int(gated)
    np.testing.assert_allclose(est.kf.x, x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(est.kf.P, P1, rtol=1e-9, atol=1e-18)
    # The corrected rates, and the Euler rates through W_η⁻¹ at the step's start.
    rates = np.array(gyro) - x1[3:]
    assert est.rates == pytest.approx(tuple(rates), abs=1e-15)
    _, th, ph = x0[:3]
    euler_rates = (math.sin(ph) / math.cos(th) * rates[1] + math.cos(ph) / math.cos(th)
                   * rates[2], math.cos(ph) * rates[1] - math.sin(ph) * rates[2],
                   rates[0] + math.sin(ph) * math.tan(th) * rates[1]
                   + math.cos(ph) * math.tan(th) * rates[2])
    assert est.euler_rates == pytest.approx(euler_rates, abs=1e-15)


def test_the_yaw_residual_is_wrapped_across_pi() -> None:
    est = _started((3.13, 0.0, 0.0), (0.0, 0.0, 0.0))
    x0, P0 = est.kf.x.copy(), est.kf.P.copy()
    s = _sample(0, (-3.13, 0.0, 0.0), (0.0, 0.0, 0.0))  # 0.023 rad further round
    est.update(s)
    x1, _, _ = _textbook(x0, P0, 0.02, s)
    assert est.euler[0] == pytest.approx(x1[0], abs=1e-12)
    # Moved a little towards −3.13 the short way (past π), not 6 rad back the long way.
    assert abs(_wrap(est.euler[0] - 3.13)) < 0.03
