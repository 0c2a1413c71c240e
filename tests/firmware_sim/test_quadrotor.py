"""The quadrotor plant (seed 002, (16)–(19)) against hand-derived cases and an independent model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_mixing import mix, mixing_matrix, wrench
from firmware_sim.vehicle.quadrotor_params import (
    QuadrotorParams,
    hummingbird,
    ozawa_chaumette,
    sphere_and_motors_inertia,
)
from protocol.frames import euler_zyx_to_R

HB = hummingbird()


# -- parameters ---------------------------------------------------------------------------------
def test_sphere_and_motors_inertia_by_hand() -> None:
    # 2/5·1·0.1² = 0.004; 2·0.2²·0.05 = 0.004; 4·0.2²·0.05 = 0.008.
    assert sphere_and_motors_inertia(1.0, 0.1, 0.05, 0.2) == pytest.approx((0.008, 0.008, 0.012))


def test_hummingbird_reproduces_the_published_airframe() -> None:
    """RotorPy's hummingbird_params.py: 0.5 kg, I = (3.65, 3.68, 7.03)e-3, ℓ = 0.17 m."""
    assert HB.mass_kg == pytest.approx(0.500)
    for ours, published in zip(HB.inertia_kg_m2, (3.65e-3, 3.68e-3, 7.03e-3), strict=True):
        assert ours == pytest.approx(published, rel=0.008)
    assert HB.k1_n == pytest.approx(5.57e-6 * 1500 ** 2)
    assert HB.torque_ratio_m == pytest.approx(1.36e-7 / 5.57e-6)
    assert 4 * HB.k1_n * HB.hover_delta == pytest.approx(HB.mass_kg * HB.gravity_m_s2)


def test_seed001_airframe_is_the_same_plant_with_its_numbers() -> None:
    p = ozawa_chaumette(d1=10.0, d2=0.5)
    assert (p.mass_kg, p.arm_length_m, p.inertia_kg_m2) == (0.90, 0.30, (1.2e-3, 1.2e-3, 2e-3))
    assert p.torque_ratio_m == pytest.approx(0.0158)
    assert (p.drag_d1, p.drag_d2) == (10.0, 0.5)


def test_bad_parameters_name_the_field() -> None:
    with pytest.raises(ValueError, match="mass_kg"):
        dataclasses.replace(HB, mass_kg=0.0)
    with pytest.raises(ValueError, match="drag_d1"):
        dataclasses.replace(HB, drag_d1=-1.0)


# -- mixing ---------------------------------------------------------------------------------------
def test_mixing_matrix_has_the_corrected_row_3() -> None:
    ell, k1, k2 = HB.arm_length_m, HB.k1_n, HB.k2_nm
    M = mixing_matrix(HB)
    assert M[2].tolist() == pytest.approx([ell * k1, 0.0, -ell * k1, 0.0])
    assert M[1].tolist() == pytest.approx([0.0, -ell * k1, 0.0, ell * k1])
    assert M[3].tolist() == pytest.approx([-k2, k2, -k2, k2])
    # The printed row 3 (ℓk1, 0, ℓk1, 0) makes 𝓜 singular: no 𝓜⁻¹ could exist.
    printed = M.copy()
    printed[2] = [ell * k1, 0.0, ell * k1, 0.0]
    assert abs(np.linalg.det(printed)) < 1e-12 * abs(np.linalg.det(M))


def test_mix_is_the_inverse_of_the_matrix_and_matches_the_notes() -> None:
    rng = np.random.default_rng(0)
    inv = np.linalg.inv(mixing_matrix(HB))
    for _ in range(20):
        w = rng.normal(size=4) * (5.0, 0.3, 0.3, 0.05)
        d = mix(*w, HB)
        assert np.asarray(d) == pytest.approx(inv @ w, rel=1e-12, abs=1e-14)
        assert wrench(d, HB) == pytest.approx(tuple(w), rel=1e-12, abs=1e-12)
    # Hand values (seed-002 notes): δ_f = F/4k1 + τθ/2ℓk1 − τψ/4k2 for a pure pitch torque.
    ell, k1 = HB.arm_length_m, HB.k1_n
    df, dr, db, dl = mix(0.0, 0.0, 0.1, 0.0, HB)
    assert (df, dr, db, dl) == pytest.approx((0.1 / (2 * ell * k1), 0.0, -0.1 / (2 * ell * k1),
                                              0.0))


def _accel_after_one_step(delta: tuple[float, float, float, float]) -> tuple[float, ...]:
    q = Quadrotor(dataclasses.replace(HB, motor_time_constant_s=0.0), 1000)
    q.reset(0, (0.0, 0.0, -10.0))
    q.set_motor_commands(delta)
    q.step()
    return tuple(q.x[9:12])


def test_motor_signs_in_body_frd() -> None:
    """Left lift rolls right-side down (+p), front lift pitches nose up (+q), the CCW right/left
    rotors' reaction yaws clockwise seen from above (+r)."""
    h = HB.hover_delta
    p, q, r = _accel_after_one_step((h, h, h, h + 0.01))
    assert p > 0 and abs(q) < 1e-12 and r > 0
    p, q, r = _accel_after_one_step((h + 0.01, h, h, h))
    assert q > 0 and abs(p) < 1e-12 and r < 0


# -- dynamics -----------------------------------------------------------------------------------
def test_free_fall_is_a_parabola_and_hover_is_an_equilibrium() -> None:
    q = Quadrotor(HB, 1000)
    q.reset(0, (1.0, 2.0, -100.0), hover_motors=False)
    for _ in range(2000):
        q.step()
    g = HB.gravity_m_s2
    assert q.x[2] == pytest.approx(-100.0 + 0.5 * g * 4.0, abs=1e-9)
    assert q.velocity_ned()[2] == pytest.approx(2 * g, abs=1e-9)
    assert q.specific_force == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    q.reset(0, (0.0, 0.0, -5.0), euler=(0.0, 0.0, 1.0))
    q.set_motor_commands((HB.hover_delta,) * 4)
    for _ in range(5000):
        q.step()
    assert q.x == pytest.approx([0.0, 0.0, -5.0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0], abs=1e-9)
    assert q.specific_force == pytest.approx((0.0, 0.0, -HB.gravity_m_s2))


def test_motor_lag_is_first_order() -> None:
    q = Quadrotor(HB, 1000)
    q.reset(0, (0.0, 0.0, -50.0))
    q.set_motor_commands((0.5,) * 4)
    for _ in range(10):
        q.step()
    tau = HB.motor_time_constant_s
    expect = 0.5 + (HB.hover_delta - 0.5) * math.exp(-0.010 / tau)
    assert q.delta == pytest.approx([expect] * 4, rel=1e-12)
    q.set_motor_commands((1.5, -1.0, 0.2, 0.2))  # saturated to [0, 1]
    assert q.delta_cmd == [1.0, 0.0, 0.2, 0.2]


def _independent_rhs(params: QuadrotorParams, delta: np.ndarray):
    """(16)–(19) written again with matrices (frames' R, J ω × ω), for scipy's integrator."""
    J = np.diag(params.inertia_kg_m2)
    M = mixing_matrix(params)
    tau = params.motor_time_constant_s

    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        x = s[:12]
        d = s[12:]
        F, tp, tt, ty = M @ d
        phi, theta, psi = x[6:9]
        R = euler_zyx_to_R(psi, theta, phi)
        v, w = x[3:6], x[9:12]
        g = params.gravity_m_s2
        dv = -np.cross(w, v) + R.T @ np.array([0.0, 0.0, g]) + np.array([0.0, 0.0, -F]) / \
            params.mass_kg
        Winv = np.array([[1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
                         [0, math.cos(phi), -math.sin(phi)],
                         [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]])
        dw = np.linalg.solve(J, np.array([tp, tt, ty]) - np.cross(w, J @ w))
        dd = (delta - d) / tau
        return np.concatenate([R @ v, dv, Winv @ w, dw, dd])

    return rhs


_SEGMENTS = 6  # 0.2 s each


def _commands() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [HB.hover_delta * (1 + 0.05 * rng.normal(size=4)) for _ in range(_SEGMENTS)]


_X0 = [0.5, -0.3, -20.0, 1.0, -0.5, 0.2, 0.1, -0.2, 0.5, 0.8, -0.6, 0.3]


def _fly_ours(dt_us: int) -> np.ndarray:
    q = Quadrotor(HB, dt_us)
    q.reset(0, tuple(_X0[:3]), tuple(_X0[6:9]), tuple(_X0[3:6]), tuple(_X0[9:12]))
    for delta in _commands():  # segments of constant random commands
        q.set_motor_commands(tuple(delta))
        for _ in range(200_000 // dt_us):
            q.step()
    return np.array(q.x + q.delta)


def _fly_scipy() -> np.ndarray:
    s = np.array(_X0 + [HB.hover_delta] * 4)
    for delta in _commands():
        s = solve_ivp(_independent_rhs(HB, delta), (0.0, 0.2), s, rtol=1e-10,
                      atol=1e-12).y[:, -1]
    return s


def test_step_agrees_with_scipy_on_an_independent_model() -> None:
    """The plant is (16)–(19): it converges, at second order, to an independent implementation
    (1.2 s of a tumbling, accelerating flight; RK45 at rtol 1e-10)."""
    ref = _fly_scipy()
    err_1ms = np.abs(_fly_ours(1000) - ref)
    assert err_1ms[:3].max() < 1e-4  # m, after ~4 m of travel at ~1 rad/s
    assert err_1ms[3:12].max() < 2e-4  # m/s, rad, rad/s
    assert err_1ms[12:].max() < 1e-12  # the motor lag is exact
    ratio = err_1ms[:12].max() / np.abs(_fly_ours(500) - ref)[:12].max()
    assert 3.0 < ratio < 5.0  # halving dt quarters the error: second order


def test_torque_free_tumble_conserves_energy_and_momentum() -> None:
    p = dataclasses.replace(HB, gravity_m_s2=0.0)
    q = Quadrotor(p, 1000)
    q.reset(0, (0.0, 0.0, -10.0), (0.1, 0.2, 0.3), rates=(2.0, -1.0, 1.5), hover_motors=False)
    J = np.array(p.inertia_kg_m2)
    w0 = np.array(q.x[9:12])
    R0 = euler_zyx_to_R(q.x[8], q.x[7], q.x[6])
    for _ in range(3000):
        q.step()
    w = np.array(q.x[9:12])
    R = euler_zyx_to_R(q.x[8], q.x[7], q.x[6])
    assert 0.5 * J @ w ** 2 == pytest.approx(0.5 * J @ w0 ** 2, rel=1e-5)
    # Angular momentum is constant in the inertial frame.
    L0 = R0 @ (J * w0)
    assert np.abs(R @ (J * w) - L0).max() < 1e-4 * np.linalg.norm(L0)


def test_seed001_quadratic_damping() -> None:
    """b1 = d1 Q(v) v: terminal fall speed √(mg/d1); b2 = d2 Q(ω) ω: ṗ = −(d2/J) p²."""
    p = ozawa_chaumette(d1=2.0, d2=1e-3)
    q = Quadrotor(p, 1000)
    q.reset(0, (0.0, 0.0, -1e4), hover_motors=False)
    for _ in range(10000):
        q.step()
    assert q.velocity_ned()[2] == pytest.approx(math.sqrt(p.mass_kg * p.gravity_m_s2 / 2.0),
                                                rel=1e-6)
    assert q.specific_force[2] == pytest.approx(-p.gravity_m_s2, rel=1e-6)  # drag balances g
    p0 = 5.0
    q.reset(0, (0.0, 0.0, -1e4), rates=(p0, 0.0, 0.0), hover_motors=False)
    for _ in range(1000):
        q.step()
    Jx = p.inertia_kg_m2[0]
    assert q.x[9] == pytest.approx(p0 / (1 + p.drag_d2 * p0 * 1.0 / Jx), rel=1e-5)


def test_ground_contact() -> None:
    q = Quadrotor(HB, 1000)
    q.reset(0, (0.0, 0.0, 0.0), hover_motors=False)
    for _ in range(500):
        q.step()
    assert q.on_ground and q.x[:6] == [0.0] * 6
    assert q.specific_force == pytest.approx((0.0, 0.0, -HB.gravity_m_s2))
    q.set_motor_commands((2 * HB.hover_delta,) * 4)  # twice the weight: lifts off
    for _ in range(500):
        q.step()
    assert not q.on_ground and q.x[2] < -0.1
    q.set_motor_commands((0.0,) * 4)  # falls back and comes to rest, level
    q.x[6] = 0.1
    for _ in range(2000):
        q.step()
    assert q.on_ground and q.x[2] == 0.0 and q.x[6] == 0.0
    # Touching down tilted by 30° with the thrust at 95 % of the weight: it rests, level; at
    # rest the motor lag still runs and time advances.
    q.reset(0, (0.0, 0.0, -0.001), euler=(math.radians(30.0), 0.0, 0.0))
    q.set_motor_commands((0.95 * HB.hover_delta,) * 4)
    for _ in range(300):
        q.step()
    assert q.on_ground and q.x[6] == 0.0 and q.x[2] == 0.0
    assert q.delta == pytest.approx([0.95 * HB.hover_delta] * 4, rel=1e-9)
    assert q.t_us == 300_000


def test_pitch_singularity_raises_instead_of_nan() -> None:
    q = Quadrotor(HB, 1000)
    q.reset(0, (0.0, 0.0, -100.0), (0.0, math.radians(89.5), 0.0), rates=(0.0, 5.0, 0.0))
    with pytest.raises(ValueError, match="singular"):
        for _ in range(100):
            q.step()
