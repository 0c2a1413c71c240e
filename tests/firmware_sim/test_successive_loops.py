"""Successive loop closure (seed 002, §7): gain rules, inversion (66)–(68), PID, eq. (72)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.control.successive_loops import (
    Pid,
    PidGains,
    VisionAltitudeHold,
    design_gains,
    dominant_damping,
    double_integrator_gains,
    invert_virtual_inputs,
    target_feedforward_v1,
    vision_altitude_uz,
)
from firmware_sim.vehicle.quadrotor_params import hummingbird
from protocol.frames import ned_to_v1

HB = hummingbird()


def test_gain_rules_by_hand() -> None:
    """k_p = M/A; k_d gives s² + b k_d s + b k_p the damping 0.9; k_i = k_p ω_n / 10."""
    g = double_integrator_gains(b=1 / 0.004, M=0.4, A=0.2)
    assert g.kp == pytest.approx(2.0)
    wn = math.sqrt(2.0 / 0.004)
    assert g.kd == pytest.approx(2 * 0.9 * wn * 0.004)
    assert g.ki == pytest.approx(2.0 * wn / 10)
    roots = np.roots([1.0, g.kd / 0.004, g.kp / 0.004])  # the PD loop's poles
    assert -roots[0].real / abs(roots[0]) == pytest.approx(0.9)
    assert abs(roots[0]) == pytest.approx(wn)


def test_designed_loops_for_the_hummingbird() -> None:
    gains = design_gains(HB)
    Jx, Jy, Jz = HB.inertia_kg_m2
    # Roll torque at hover: one side's motor to zero, the other doubled: 2ℓ·k1·δ_h = ℓ m g / 2.
    assert gains.roll.limit == pytest.approx(HB.arm_length_m * HB.mass_kg * HB.gravity_m_s2 / 2)
    assert gains.roll.kp == pytest.approx(gains.roll.limit / math.radians(20.0))
    assert gains.x.limit == pytest.approx(HB.gravity_m_s2 * math.tan(math.radians(20.0)))
    assert gains.x.kp == pytest.approx(gains.x.limit / 2.0)
    # Bandwidth separation of successive loop closure: inner ≫ outer.
    wn_roll = math.sqrt(gains.roll.kp / Jx)
    wn_x = math.sqrt(gains.x.kp)
    assert wn_roll / wn_x > 10
    # The small integrators leave every loop's dominant damping near 0.9.
    for loop, b in ((gains.roll, 1 / Jx), (gains.pitch, 1 / Jy), (gains.yaw, 1 / Jz),
                    (gains.x, 1.0), (gains.y, 1.0), (gains.z, 1.0)):
        assert 0.85 <= dominant_damping(loop, b) <= 1.0


def test_inversion_recovers_the_virtual_inputs() -> None:
    """(66)–(68) then (60)–(62) at the commanded attitude gives back (u_x, u_y, u_z)."""
    rng = np.random.default_rng(0)
    m, g = HB.mass_kg, HB.gravity_m_s2
    for _ in range(20):
        u_x, u_y, u_z = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-4, 4)
        theta = 0.0
        for _ in range(50):  # (67) uses cos θ of the attitude reached: iterate to it
            phi_c, theta_c, F = invert_virtual_inputs(u_x, u_y, u_z, 0.0, theta, m, g)
            theta = theta_c
        phi_c, theta_c, F = invert_virtual_inputs(u_x, u_y, u_z, phi_c, theta_c, m, g)
        assert -math.cos(phi_c) * math.sin(theta_c) * F / m == pytest.approx(u_x)  # (60)
        assert math.sin(phi_c) * F / m == pytest.approx(u_y)  # (61)
        assert g - math.cos(phi_c) * math.cos(theta_c) * F / m == pytest.approx(u_z)  # (62)
    with pytest.raises(ValueError, match="u_z"):
        invert_virtual_inputs(0.0, 0.0, g, 0.0, 0.0, m, g)


def test_pid_signs_saturation_and_anti_windup() -> None:
    pid = Pid(PidGains(kp=2.0, kd=1.0, ki=0.5, limit=1.0, i_limit=0.2, i_zone=0.5))
    assert pid.update(0.1, 0.0, 0.01) == pytest.approx(-0.2 - 0.5 * 0.001)
    pid.reset()
    # A large error saturates the output: the integrator neither winds (outside its zone) ...
    for _ in range(1000):
        assert pid.update(3.0, 0.0, 0.01) == -1.0
    assert pid.integral == 0.0
    # ... nor, inside it, beyond i_limit / k_i.
    for _ in range(10000):
        pid.update(0.4, -0.8, 0.01)
    assert pid.integral == pytest.approx(0.2 / 0.5)


def test_vision_altitude_law_linearises_to_the_altimeter_pd() -> None:
    """(72) with k̂ = fS·k near ε_s = ε_s^d is u_z = −k_p (p_z − p_z^d) − k_d ṗ_z."""
    f, S, kp, kd = 554.0, 0.5, 2.45, 2.8
    h_des, h, w = 6.0, 6.05, 0.1  # p_z = −h; ṗ_z = w
    eps_des, eps = f * S / h_des, f * S / h
    eps_dot = eps * eps * w / (f * S)  # (69)
    uz = vision_altitude_uz(eps, eps_dot, eps_des, w, 0.0, f * S * kp, f * S * kd, 0.0)
    # (72) keeps the exact ε geometry, so it differs from the PD by second-order terms only.
    assert uz == pytest.approx(-kp * (-h + h_des) - kd * w, rel=0.02)


def test_target_feedforward_in_the_vehicle_1_frame() -> None:
    """ṁ and m̈ from (V_t, u₁, u₂, ψ̃) equal the robot's NED motion resolved in v1."""
    V, u1, u2, psi_t, psi = 1.2, 0.3, 0.2, 0.7, 1.1
    vel_ned = (V * math.cos(psi_t), V * math.sin(psi_t))
    acc_ned = (u1 * math.cos(psi_t) - V * u2 * math.sin(psi_t),
               u1 * math.sin(psi_t) + V * u2 * math.cos(psi_t))
    mdot, mddot = target_feedforward_v1(V, u1, u2, psi - psi_t)
    assert mdot == pytest.approx(ned_to_v1(*vel_ned, psi))
    assert mddot == pytest.approx(ned_to_v1(*acc_ned, psi))


def test_vision_altitude_hold_differentiates_the_frames() -> None:
    """A ramp ε_s = 40 + 2t px seen at 20 Hz: ε̇_s → 2 px/s; k̂ = fS·k of the altimeter loop."""
    z = design_gains(HB).z
    hold = VisionAltitudeHold.from_altitude_gains(z, 554.0, 0.5)
    assert hold.khat == pytest.approx((277.0 * z.kp, 277.0 * z.kd, 277.0 * z.ki))
    assert hold.u_z(46.0, 0.0, 0.005) == 0.0  # no frame yet
    for k in range(40):
        hold.frame(40.0 + 2.0 * 0.05 * k, 0.05)
    assert hold.eps_dot == pytest.approx(2.0, rel=1e-6)
    # Hovering too high (ε_s below ε_s^d, ε̇_s = 0): u_z > 0, i.e. p̈_z > 0, descend.
    still = VisionAltitudeHold.from_altitude_gains(z, 554.0, 0.5)
    for _ in range(5):
        still.frame(40.0, 0.05)
    assert still.u_z(41.0, 0.0, 0.005) == pytest.approx(277.0 * z.kp * 1.0 / 40.0 ** 2)
    assert still.u_z(80.0, 0.0, 0.005) == z.limit  # saturated
