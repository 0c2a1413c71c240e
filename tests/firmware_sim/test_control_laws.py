"""The sPD laws of section VI against their closed loops on the ideal double integrator
(eqs. 60–63, 67–72), the Lyapunov function (75) under saturation, and the linearising torque
(48) on the full nonlinear rigid body."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from firmware_sim.config import ControlGains
from firmware_sim.control.spd import saturate, spd
from firmware_sim.mcu1.altitude_loop import altitude_thrust
from firmware_sim.mcu1.attitude_loop import attitude_spd, linearising_torque
from firmware_sim.mcu2.lateral_loop import position_spd
from firmware_sim.vehicle.params import VehicleParams
from protocol.frames import body_rates_to_euler_rates

GAINS = ControlGains()
H = 1e-3  # RK4 step


def rk4(accel: Callable[[float, float], float], x0: float, v0: float, t_end: float,
        h: float = H) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate ẍ = accel(x, ẋ); return t, x, ẋ."""
    n = int(round(t_end / h))
    xs, vs = np.empty(n + 1), np.empty(n + 1)
    x, v = x0, v0
    xs[0], vs[0] = x, v
    for i in range(n):
        k1x, k1v = v, accel(x, v)
        k2x, k2v = v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, accel(x + h * k3x, v + h * k3v)
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        xs[i + 1], vs[i + 1] = x, v
    return np.arange(n + 1) * h, xs, vs


def analytic(kd: float, kp: float, x0: float, v0: float, t: np.ndarray) -> np.ndarray:
    """x(t) of ẍ + kd ẋ + kp x = 0 with x(0) = x0, ẋ(0) = v0 (any damping)."""
    disc = kd * kd - 4 * kp
    if disc > 1e-12:
        s1, s2 = (-kd + math.sqrt(disc)) / 2, (-kd - math.sqrt(disc)) / 2
        c1 = (v0 - s2 * x0) / (s1 - s2)
        return c1 * np.exp(s1 * t) + (x0 - c1) * np.exp(s2 * t)
    if disc < -1e-12:
        a, w = -kd / 2, math.sqrt(-disc) / 2
        return np.exp(a * t) * (x0 * np.cos(w * t) + (v0 - a * x0) / w * np.sin(w * t))
    a = -kd / 2
    return np.exp(a * t) * (x0 + (v0 - a * x0) * t)


# -- σ_p --------------------------------------------------------------------------------------
def test_saturate_is_sigma_p_of_eq_60() -> None:
    p = 2.5
    for s in np.linspace(-10, 10, 401):
        want = p if s > p else (-p if s < -p else s)
        assert saturate(float(s), p) == want
    assert saturate(p, p) == p and saturate(-p, p) == -p
    assert saturate(1e300, p) == p and saturate(-1e300, p) == -p
    assert spd(0.4, -0.1, kp=2.0, kd=3.0, limit=10.0) == pytest.approx(-2.0 * 0.4 + 3.0 * 0.1)
    assert spd(10.0, 0.0, kp=2.0, kd=3.0, limit=1.5) == -1.5


# -- closed loops on the ideal double integrator --------------------------------------------
ATTITUDE_AXES = {
    "yaw (61)": (0, GAINS.a1, GAINS.a2),
    "pitch (62)": (1, GAINS.a3, GAINS.a4),
    "roll (63)": (2, GAINS.a5, GAINS.a6),
}


@pytest.mark.parametrize("axis", list(ATTITUDE_AXES), ids=list(ATTITUDE_AXES))
def test_attitude_spd_closed_loop_is_the_linear_second_order_system(axis: str) -> None:
    idx, kd, kp = ATTITUDE_AXES[axis]
    a = (GAINS.a1, GAINS.a2, GAINS.a3, GAINS.a4, GAINS.a5, GAINS.a6)
    psi_d = 0.3 if idx == 0 else 0.0

    def accel(x: float, v: float) -> float:
        euler = [0.0, 0.0, 0.0]
        rates = [0.0, 0.0, 0.0]
        euler[idx], rates[idx] = x, v
        if idx == 0:
            euler[0] += psi_d  # ψ measured about the setpoint
        return attitude_spd(tuple(euler), tuple(rates), psi_d, a, GAINS.sigma_a)[idx]

    x0, v0 = math.radians(5.0), 0.02
    t, x, _ = rk4(accel, x0, v0, 30.0)
    np.testing.assert_allclose(x, analytic(kd, kp, x0, v0, t), atol=1e-4 * x0, rtol=0)
    # Slow Table I poles (s² + 2 s + 0.3: −0.16 s⁻¹ for pitch/roll), yet they converge.
    assert abs(x[-1]) < abs(x0)


def test_attitude_spd_leaves_other_axes_alone() -> None:
    a = (GAINS.a1, GAINS.a2, GAINS.a3, GAINS.a4, GAINS.a5, GAINS.a6)
    out = attitude_spd((0.0, 0.1, 0.0), (0.0, 0.0, 0.0), 0.0, a, GAINS.sigma_a)
    assert out == pytest.approx((0.0, -GAINS.a4 * 0.1, 0.0))
    # Yaw error is wrapped: 350° from a 0° setpoint is −10°.
    yaw = attitude_spd((math.radians(350), 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, a, 1e9)[0]
    assert yaw == pytest.approx(GAINS.a2 * math.radians(10))


@pytest.mark.parametrize("axis", ["x (70)", "y (71)"])
def test_position_spd_closed_loop(axis: str) -> None:
    idx = 0 if axis.startswith("x") else 1
    kd, kp = (GAINS.b1, GAINS.b2) if idx == 0 else (GAINS.b3, GAINS.b4)
    setpoint = (0.0, 1.40)

    def accel(x: float, v: float) -> float:
        pos, vel = [0.0, 1.40], [0.0, 0.0]
        pos[idx] = setpoint[idx] + x
        vel[idx] = v
        return position_spd(tuple(pos), tuple(vel), setpoint,
                            (GAINS.b1, GAINS.b2, GAINS.b3, GAINS.b4), GAINS.sigma_b)[idx]

    x0, v0 = 0.10, -0.05
    t, x, _ = rk4(accel, x0, v0, 20.0)
    np.testing.assert_allclose(x, analytic(kd, kp, x0, v0, t), atol=1e-4 * x0, rtol=0)


def test_altitude_thrust_compensates_gravity_and_drag_eq_72() -> None:
    v = VehicleParams()
    m, g, kdz = v.mass_kg, v.gravity_m_s2, v.drag_n_per_m_s[2]
    z_d = 0.60

    def accel(e: float, vz: float) -> float:
        u = altitude_thrust(z_d + e, vz, z_d, GAINS.b5, GAINS.b6, GAINS.sigma_b, m, g, kdz)
        return (u - m * g - kdz * vz) / m  # the plant: thrust, gravity, drag −k_dz ż

    e0, v0 = -0.05, 0.0
    t, e, _ = rk4(accel, e0, v0, 15.0)
    np.testing.assert_allclose(e, analytic(GAINS.b5, GAINS.b6, e0, v0, t), atol=1e-4 * 0.05,
                               rtol=0)
    # At the setpoint and at rest the law asks exactly for the weight.
    assert altitude_thrust(z_d, 0.0, z_d, GAINS.b5, GAINS.b6, GAINS.sigma_b, m, g, kdz) == \
        pytest.approx(m * g)


# -- saturation and the Lyapunov function (75) ------------------------------------------------
def integral_sigma(s: np.ndarray, p: float) -> np.ndarray:
    """∫₀ˢ σ_p(t) dt."""
    a = np.abs(s)
    return np.where(a <= p, 0.5 * s * s, p * a - 0.5 * p * p)


def lyapunov(x: np.ndarray, v: np.ndarray, k1: float, k2: float, p: float) -> np.ndarray:
    """V(x1, x2) of eq. (75) for ẍ = −σ_p(k1 x1 + k2 x2)."""
    return integral_sigma(k1 * x + k2 * v, p) + 0.5 * k1 * v * v


@pytest.mark.parametrize("law", ["position", "pitch"])
def test_saturated_loop_has_nonincreasing_lyapunov_function(law: str) -> None:
    if law == "position":
        kd, kp, p = GAINS.b1, GAINS.b2, 0.2  # σ_b = 0.2 m/s², reached at once from 2 m

        def accel(x: float, v: float) -> float:
            return position_spd((x, 0.0), (v, 0.0), (0.0, 0.0),
                                (GAINS.b1, GAINS.b2, GAINS.b3, GAINS.b4), p)[0]
        x0, v0, t_end = 2.0, 0.5, 80.0
    else:
        kd, kp, p = GAINS.a3, GAINS.a4, 0.05  # σ_a = 0.05 rad/s²

        def accel(x: float, v: float) -> float:
            a = (GAINS.a1, GAINS.a2, GAINS.a3, GAINS.a4, GAINS.a5, GAINS.a6)
            return attitude_spd((0.0, x, 0.0), (0.0, v, 0.0), 0.0, a, p)[1]
        x0, v0, t_end = math.radians(40), 0.3, 120.0

    t, x, v = rk4(accel, x0, v0, t_end)
    s = kp * x + kd * v
    assert np.max(np.abs(s)) > 3 * p  # the saturation really was active
    V = lyapunov(x, v, kp, kd, p)
    assert V[0] > 0
    assert np.all(np.diff(V) <= 1e-12 * V[0])  # (76): V̇ = −k2 σ_p² ≤ 0
    assert V[-1] < 1e-6 * V[0]
    assert abs(x[-1]) < 1e-3 * abs(x0) and abs(v[-1]) < 1e-3


# -- the linearising torque (48) on the nonlinear rigid body ------------------------------------
def test_linearising_torque_makes_euler_angles_a_double_integrator() -> None:
    v = VehicleParams()
    J = np.array(v.inertia())
    kf = np.array(v.friction_nm_per_rad_s)
    a = (GAINS.a1, GAINS.a2, GAINS.a3, GAINS.a4, GAINS.a5, GAINS.a6)
    eta0 = np.radians([5.0, 5.0, 5.0])  # (ψ, θ, φ)

    def deriv(state: np.ndarray) -> np.ndarray:
        eta, w = state[:3], state[3:]
        psi, theta, phi = eta
        eta_dot = np.array(body_rates_to_euler_rates(*w, theta, phi))
        tau_tilde = attitude_spd(tuple(eta), tuple(eta_dot), 0.0, a, GAINS.sigma_a)
        tau = np.array(linearising_torque(tau_tilde, tuple(eta), tuple(w), tuple(J),
                                          tuple(kf)))
        w_dot = (tau - np.cross(w, J * w) - kf * w) / J  # J Ω̇ = τ − Ω × JΩ − k_f Ω
        return np.concatenate([eta_dot, w_dot])

    h, t_end = 5e-3, 20.0
    n = int(round(t_end / h))
    state = np.concatenate([eta0, np.zeros(3)])
    traj = np.empty((n + 1, 3))
    traj[0] = eta0
    for i in range(n):
        k1 = deriv(state)
        k2 = deriv(state + 0.5 * h * k1)
        k3 = deriv(state + 0.5 * h * k2)
        k4 = deriv(state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        traj[i + 1] = state[:3]
    t = np.arange(n + 1) * h
    for idx, (kd, kp) in enumerate([(a[0], a[1]), (a[2], a[3]), (a[4], a[5])]):
        ideal = analytic(kd, kp, eta0[idx], 0.0, t)
        err = np.max(np.abs(traj[:, idx] - ideal))
        assert err < 0.02 * eta0[idx], (idx, math.degrees(err))


def test_linearising_torque_at_rest_is_inertia_times_wanted_acceleration() -> None:
    J = (0.02, 0.03, 0.04)
    tau = linearising_torque((0.1, 0.2, 0.3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), J,
                             (0.005, 0.005, 0.008))
    # Level and at rest, W_η maps (ψ̈, θ̈, φ̈) to (ṙ, q̇, ṗ): τ = (J_x φ̈, J_y θ̈, J_z ψ̈).
    assert tau == pytest.approx((0.02 * 0.3, 0.03 * 0.2, 0.04 * 0.1))
    # Rates add the friction k_f Ω and Ω × JΩ it cancels.
    tau2 = linearising_torque((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), J,
                              (0.005, 0.005, 0.008))
    assert tau2 == pytest.approx((0.005, 0.0, 0.0))
