"""The control law (56) of seed 001: the signs the seed prints inconsistently, settled by
numbers, and the closed loop's linearisation against the derivation in docs/seed001_ibvs.md.

Scaffolding, not a plant: a minimal rigid body (thrust along body z, torque, gravity,
optional drag) lives in this file only, integrated by RK4 or linearised by central
differences. The landmarks are projected through the real downward camera.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.control.ibvs_spring import (
    E_HAT,
    SpringIbvsGains,
    desired_view,
    gravity_direction,
    horizontal_force,
    horizontal_gain,
    spring_ibvs_control,
    virtual_spring_torque,
)
from firmware_sim.control.image_moments import point_moments, skew
from firmware_sim.vehicle.landmarks import DEFAULT_LANDMARKS_W, DownwardCameraSpec
from protocol.config import ConfigError, build

I_HAT = np.diag([1.20e-3, 1.20e-3, 2.00e-3])  # Î of §6, kg·m²
GAINS = SpringIbvsGains()
CAMERA = DownwardCameraSpec().camera()
LANDMARKS = np.asarray(DEFAULT_LANDMARKS_W)
P_SH1 = np.array([[-1.0, 0, 0], [0, 1.0, 0]])  # (41), verified in test_image_moments
A_POSE = (0.0, np.array([0.0, 0.0, 0.5]))  # point A of Table 2
B_POSE = (0.2 * math.pi, np.array([0.5, 0.5, 5.5]))  # point B


def yaw_R(yaw: float) -> np.ndarray:
    return Rotation.from_euler("z", yaw).as_matrix()


def image_points(R_WB: np.ndarray, p_WB: np.ndarray) -> np.ndarray:
    Xc = CAMERA.points_in_camera(LANDMARKS, R_WB, p_WB)
    return Xc[:, :2] / Xc[:, 2:3]


def view_of(pose):
    yaw, p = pose
    return desired_view(image_points(yaw_R(yaw), p), float(p[2]))


def tilt_deg(R: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, -float(gravity_direction(R)[2])))))


# ---- kinematics the law rests on -------------------------------------------------------------

def test_gravity_direction_moves_as_y_cross_omega_not_as_printed_in_50():
    """ʳẏ = ʳy × ʳω = [ʳy]× ʳω for a world-fixed direction seen from the body; (50) prints
    ʳω × ʳy, the opposite sign — the root of the (55)/(57) disagreement."""
    R = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    omega = np.array([0.7, -1.1, 0.4])
    h = 1e-6
    y_dot = (gravity_direction(R @ Rotation.from_rotvec(omega * h).as_matrix())
             - gravity_direction(R @ Rotation.from_rotvec(-omega * h).as_matrix())) / (2 * h)
    y = gravity_direction(R)
    np.testing.assert_allclose(y_dot, skew(y) @ omega, atol=1e-8)
    assert np.linalg.norm(y_dot - np.cross(omega, y)) > 1.0


def test_48_holds_with_a_minus_sign_for_the_printed_H_h():
    """K_hΔs_h := −(P_sh1ᵀ)⁺ h_g(ʳy) (46) moves as −H_h ʳω with H_h as printed in (49)."""
    R = Rotation.from_rotvec([0.12, -0.2, 0.5]).as_matrix()
    omega = np.array([0.4, 0.9, -0.3])
    h = 1e-6
    P_pinv = np.linalg.pinv(P_SH1.T)

    def khds(Rm):
        return -P_pinv @ horizontal_force(gravity_direction(Rm), GAINS.mass_kg, GAINS.g)

    rate = (khds(R @ Rotation.from_rotvec(omega * h).as_matrix())
            - khds(R @ Rotation.from_rotvec(-omega * h).as_matrix())) / (2 * h)
    H_h = horizontal_gain(gravity_direction(R), GAINS.mass_kg, GAINS.g, P_SH1)
    np.testing.assert_allclose(rate, -H_h @ omega, rtol=1e-6, atol=1e-8)


def test_horizontal_force_is_horizontal():
    """h_g (44): the thrust (42) exactly cancels gravity's vertical part at any tilt."""
    for rv in ([0.2, 0.0, 0.0], [0.1, -0.3, 1.0], [-0.5, 0.4, 0.0]):
        R = Rotation.from_rotvec(rv).as_matrix()
        h_world = R @ horizontal_force(gravity_direction(R), 0.9, 9.81)
        assert abs(h_world[2]) < 1e-12


# ---- the spring: Lyapunov function along trajectories ----------------------------------------

def so3_exp(v: np.ndarray) -> np.ndarray:
    """Rodrigues' formula (cheaper than scipy per step)."""
    th = math.sqrt(float(v @ v))
    S = skew(v)
    if th < 1e-12:
        return np.eye(3) + S
    return np.eye(3) + math.sin(th) / th * S + (1 - math.cos(th)) / th**2 * (S @ S)


def attitude_run(spring_sign: float, t_end: float, h: float = 2e-4):
    """Rigid-body attitude under the spring (±u3) and the gyro damping u0 only.

    Returns V(t) of (58) restricted to attitude, the dissipated energy ∫γ|ʳω|² dt (integrated
    as a fourth RK4 state, so both share the integrator's accuracy) and the tilt (°).
    """
    K = np.array(GAINS.K)
    gamma = GAINS.gamma
    I_inv = np.linalg.inv(I_HAT)

    def f(R, w):
        tau = spring_sign * virtual_spring_torque(gravity_direction(R), K) - gamma * w
        return w, I_inv @ (tau - np.cross(w, I_HAT @ w)), gamma * float(w @ w)

    def advance(R, w, dR, dw, dt):
        return R @ so3_exp(dR * dt), w + dw * dt

    def V(R, w):
        dy = gravity_direction(R) - np.array(GAINS.e_q)
        return 0.5 * w @ I_HAT @ w + 0.5 * dy @ (K * dy)

    R = Rotation.from_rotvec([0.25, -0.15, 0.0]).as_matrix()
    w = np.array([1.0, -0.5, 0.3])
    E = 0.0
    Vs, dissipated, tilts = [V(R, w)], [E], [tilt_deg(R)]
    for _ in range(int(round(t_end / h))):
        k1 = f(R, w)
        k2 = f(*advance(R, w, *k1[:2], h / 2))
        k3 = f(*advance(R, w, *k2[:2], h / 2))
        k4 = f(*advance(R, w, *k3[:2], h))
        dR, dw, dE = [(a + 2 * b + 2 * c + d) / 6
                      for a, b, c, d in zip(k1, k2, k3, k4, strict=True)]
        R, w = advance(R, w, dR, dw, h)
        E += dE * h
        Vs.append(V(R, w))
        dissipated.append(E)
        tilts.append(tilt_deg(R))
    return np.array(Vs), np.array(dissipated), np.array(tilts)


def test_spring_sign_of_55_makes_V_a_lyapunov_function():
    """With u3 = +[ʳy]× K Δʳy (55)/(56): V(t) − V(0) = −∫γ|ʳω|² dt along the trajectory
    (V̇ = −γ|ʳω|², the attitude part of (59)) and the tilt returns to level."""
    V, dissipated, tilt = attitude_run(+1.0, 0.6)
    assert np.all(np.diff(V) <= 1e-12)
    np.testing.assert_allclose(V - V[0], -dissipated, atol=1e-5 * V[0])  # integrator error
    assert tilt[0] > 16 and tilt[-1] < 0.5


def test_spring_sign_of_57_breaks_the_energy_balance_and_flips_the_vehicle():
    """With the sign of (57) the 'spring' pushes away from level: the energy balance fails
    and the vehicle tilts past 60° within half a second."""
    V, dissipated, tilt = attitude_run(-1.0, 0.5)
    mismatch = np.max(np.abs((V - V[0]) + dissipated))
    assert mismatch > 0.1 * V[0]
    assert tilt[-1] > 60


# ---- what each term does at the pose level ------------------------------------------------

def test_at_the_desired_pose_the_law_hovers():
    view = view_of(A_POSE)
    cmd = spring_ibvs_control(image_points(yaw_R(0.0), A_POSE[1]), view,
                              gravity_direction(np.eye(3)), np.zeros(3), GAINS)
    assert cmd.thrust_n == pytest.approx(GAINS.mass_kg * GAINS.g, rel=1e-12)
    np.testing.assert_allclose(cmd.torque_nm, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.u[:2], 0.0, atol=1e-15)  # u_tran ∈ span ê (38)


def test_vertical_and_yaw_terms_restore():
    """u1 (36) with P_sv of (37): too low → more thrust; yawed +ψ → negative yaw torque."""
    view = view_of(A_POSE)
    y0 = gravity_direction(np.eye(3))
    low = spring_ibvs_control(image_points(np.eye(3), np.array([0, 0, 0.4])), view, y0,
                              np.zeros(3), GAINS)
    assert low.ds_v[0] == pytest.approx(-0.1, abs=1e-12)
    assert low.thrust_n == pytest.approx(GAINS.mass_kg * GAINS.g + 0.1 * GAINS.K_v[0])
    yawed = spring_ibvs_control(image_points(yaw_R(0.1), A_POSE[1]), view, y0, np.zeros(3),
                                GAINS)
    assert yawed.ds_v[1] == pytest.approx(0.1, abs=1e-12)
    assert yawed.torque_nm[2] == pytest.approx(-0.1 * GAINS.K_v[1], abs=1e-12)


@pytest.mark.parametrize("offset", [(0.1, 0.0), (0.0, -0.08), (-0.05, 0.07)])
def test_horizontal_term_tilts_the_thrust_toward_the_target(offset):
    """u2 (51) with H_h as printed (49): its torque turns h_g (44) toward the target. The
    sign one gets from (48) with the correct ʳẏ would turn it away."""
    view = view_of(A_POSE)
    p = A_POSE[1] + np.array([*offset, 0.0])
    cmd = spring_ibvs_control(image_points(np.eye(3), p), view, gravity_direction(np.eye(3)),
                              np.zeros(3), GAINS)
    tau = cmd.u2[3:]
    to_target = -np.array([*offset, 0.0])
    for sign, expect in ((+1.0, 1.0), (-1.0, -1.0)):
        R = Rotation.from_rotvec(sign * 1e-3 * tau).as_matrix()  # turn a little along ±τ
        h_world = R @ horizontal_force(gravity_direction(R), GAINS.mass_kg, GAINS.g)
        assert expect * (h_world @ to_target) > 0


# ---- the closed loop, linearised -------------------------------------------------------------

def closed_loop_matrix(pose, *, spring_sign=1.0, hh_sign=1.0, linear_drag=0.0,
                       gains=GAINS) -> np.ndarray:
    """A of δẋ = A δx at hover over `pose`, x = (p, rotation vector, v, ʳω), 12 states.

    Continuous-time law (no vision sampling); quadratic drag (66) vanishes at first order, so
    only `linear_drag` (N·s/m, on v) damps translation.
    """
    yaw, p0 = pose
    view = view_of(pose)
    R0 = yaw_R(yaw)
    m = gains.mass_kg

    def xdot(d):
        R = R0 @ Rotation.from_rotvec(d[3:6]).as_matrix()
        p, v, w = p0 + d[:3], d[6:9], d[9:]
        cmd = spring_ibvs_control(image_points(R, p), view, gravity_direction(R), w, gains)
        tau = cmd.torque_nm + (spring_sign - 1) * cmd.u3[3:] + (hh_sign - 1) * cmd.u2[3:]
        vdot = (R @ (cmd.thrust_n * E_HAT) - np.array([0, 0, m * gains.g]) - linear_drag * v) / m
        wdot = np.linalg.solve(I_HAT, tau - np.cross(w, I_HAT @ w))
        return np.concatenate([v, w, vdot, wdot])

    h = 1e-6
    return np.column_stack([(xdot(e * h) - xdot(-e * h)) / (2 * h) for e in np.eye(12)])


def horizontal_quartic_roots(z: float, n_ii: float, gains=GAINS) -> np.ndarray:
    """Roots of Î s⁴ + γ s³ + (k − m g Z*(1 + n_ii)) s² + m g² (docs/seed001_ibvs.md)."""
    m, g, k = gains.mass_kg, gains.g, gains.K[0]
    return np.roots([I_HAT[0, 0], gains.gamma, k - m * g * z * (1 + n_ii), 0.0, m * g * g])


def max_real(ev: np.ndarray) -> float:
    return float(np.max(ev.real))


def test_linearisation_matches_the_derived_horizontal_quartics():
    """Hover over A: the numerical eigenvalues are those of the two tilt/translation quartics
    (pitch–x with n20*, roll–y with n02*), the undamped vertical pair ±j√(k_v1/m) and the
    yaw pair of Î_z s² + γ s + k_v2 — the derivation in the docs, checked against the code."""
    ev = np.linalg.eigvals(closed_loop_matrix(A_POSE))
    m = point_moments(image_points(np.eye(3), A_POSE[1]))
    expected = np.concatenate([
        horizontal_quartic_roots(0.5, m.nu(2, 0)),
        horizontal_quartic_roots(0.5, m.nu(0, 2)),
        np.roots([GAINS.mass_kg, 0.0, GAINS.K_v[0]]),
        np.roots([I_HAT[2, 2], GAINS.gamma, GAINS.K_v[1]]),
    ])
    for e in expected:
        assert np.min(np.abs(ev - e)) < 1e-4 * max(1.0, abs(e)), (e, ev)


def test_with_linear_drag_only_the_sign_of_55_is_stable():
    """With translational damping (5 N·s/m, above the 3.2 N·s/m the docs derive) the law as
    built is asymptotically stable at A; the spring sign of (57), or H_h with the opposite
    sign, is not."""
    assert max_real(np.linalg.eigvals(closed_loop_matrix(A_POSE, linear_drag=5.0))) < -0.1
    flipped = np.linalg.eigvals(closed_loop_matrix(A_POSE, spring_sign=-1.0, linear_drag=5.0))
    assert max_real(flipped) > 5.0  # a fast real divergence: the vehicle turns over
    hh = np.linalg.eigvals(closed_loop_matrix(A_POSE, hh_sign=-1.0, linear_drag=5.0))
    assert max_real(hh) > 0.5  # drifts away from the target


def test_the_papers_law_with_quadratic_drag_only_is_not_linearly_stable():
    """No term of (56) feeds back translational velocity, so the quartic has no s¹ term and a
    complex pair sits in the right half-plane (≈ +1.1/s at A): with (66)'s purely quadratic
    drag the paper's closed loop can at best settle into a drag-limited cycle."""
    ev = np.linalg.eigvals(closed_loop_matrix(A_POSE))
    assert 0.9 < max_real(ev) < 1.3


def test_spring_cannot_hold_the_tilt_above_the_critical_height():
    """Static tilt stability needs k > m g Z*(1 + n*): with K = 10 I3 that fails at 5.5 m
    (point B's height), whatever the damping — a real eigenvalue near the quartic's."""
    above = (0.0, np.array([0.0, 0.0, 5.5]))
    ev = np.linalg.eigvals(closed_loop_matrix(above, linear_drag=5.0))
    m = point_moments(image_points(np.eye(3), above[1]))
    predicted = max_real(horizontal_quartic_roots(5.5, m.nu(2, 0)))
    assert predicted > 20
    assert max_real(ev) == pytest.approx(predicted, rel=0.02)
    assert max_real(np.linalg.eigvals(closed_loop_matrix(B_POSE, linear_drag=5.0))) > 20


# ---- configuration -----------------------------------------------------------------------

def test_gains_build_from_a_table_and_bad_values_name_the_key():
    g = build(SpringIbvsGains, {"gamma": 0.0, "K": [10.0, 10.0, 10.0]}, "ibvs")
    assert g.gamma == 0.0 and g.K_v == (1.0, 1.0)
    with pytest.raises(ConfigError, match="ibvs.gamma"):
        build(SpringIbvsGains, {"gamma": -1.0}, "ibvs")
    with pytest.raises(ConfigError, match="ibvs.K"):
        build(SpringIbvsGains, {"K": [10.0, -1.0, 10.0]}, "ibvs")
    with pytest.raises(ConfigError, match="ibvs.spring"):
        build(SpringIbvsGains, {"spring": 1.0}, "ibvs")


def test_law_refuses_an_inverted_body():
    view = view_of(A_POSE)
    R = Rotation.from_rotvec([math.pi * 0.6, 0, 0]).as_matrix()
    with pytest.raises(ValueError, match="upright"):
        spring_ibvs_control(image_points(np.eye(3), A_POSE[1]), view, gravity_direction(R),
                            np.zeros(3), GAINS)
