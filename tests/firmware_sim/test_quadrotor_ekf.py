"""The 9-state continuous–discrete EKF: Jacobians by hand and by differences; Algorithm 2."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from firmware_sim.estimation.cd_ekf import ContinuousDiscreteEKF
from firmware_sim.estimation.quadrotor_ekf import (
    PSI,
    A_matrix,
    G_matrix,
    QuadrotorEKF,
    QuadrotorEkfParams,
    c_heading,
    c_pixels,
    f,
    initial_state,
    numerical_jacobian,
)

F_PX = 554.0


def _random_point(rng: np.random.Generator) -> tuple[np.ndarray, tuple[float, ...], float, float]:
    x = np.array([*rng.normal(0, 1, 2), -rng.uniform(3, 8), *rng.normal(0, 1, 3),
                  *rng.uniform(-0.4, 0.4, 2), rng.uniform(-3, 3)])
    gyro = tuple(rng.normal(0, 0.5, 3))
    return x, gyro, -9.0 + rng.normal(), rng.uniform(0, 2)


@pytest.mark.parametrize("rotating", [True, False])
def test_A_is_the_jacobian_of_f(rotating: bool) -> None:
    rng = np.random.default_rng(0)
    for _ in range(25):
        x, gyro, a_z, V = _random_point(rng)
        A = A_matrix(x, gyro, a_z, V, rotating)
        h = 1e-6
        num = np.empty((9, 9))
        for i in range(9):
            e = np.zeros(9)
            e[i] = h
            num[:, i] = (f(x + e, gyro, a_z, V, 0.3, rotating_frame=rotating)
                         - f(x - e, gyro, a_z, V, 0.3, rotating_frame=rotating)) / (2 * h)
        assert A == pytest.approx(num, abs=1e-7)


def test_corrected_entry_9_8_by_hand() -> None:
    """∂/∂θ of ψ̇ = (q sφ + r cφ)/cθ is +(q sφ + r cφ) sθ/c²θ; the seed prints −(…) tθ/cθ."""
    phi, theta, q, r = 0.3, 0.2, 0.4, -0.7
    x = np.zeros(9)
    x[6], x[7] = phi, theta
    A = A_matrix(x, (0.1, q, r), -9.8)
    qr = q * math.sin(phi) + r * math.cos(phi)
    hand = qr * math.sin(theta) / math.cos(theta) ** 2
    printed = -qr * math.tan(theta) / math.cos(theta)
    assert A[8, 7] == pytest.approx(hand, rel=1e-12)
    assert A[8, 7] == pytest.approx(-printed, rel=1e-12) and hand != pytest.approx(printed)


def test_A_reduces_to_the_seeds_printed_matrix() -> None:
    """Without the rotating-frame terms and target motion, A is the seed's printed A (its 9×9
    part, entry (9, 8) corrected); with them, at p = ṗ = 0, only ±ψ̇ couplings are added."""
    phi, theta, p, q, r, a_z = 0.1, -0.25, 0.2, 0.3, -0.4, -9.6
    x = np.zeros(9)
    x[6], x[7], x[8] = phi, theta, 1.1
    sf, cf, st, ct, tt = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), \
        math.tan(theta)
    printed = np.zeros((9, 9))
    printed[0, 3] = printed[1, 4] = printed[2, 5] = 1.0
    printed[3, 6], printed[3, 7] = -sf * st * a_z, cf * ct * a_z
    printed[4, 6] = -cf * a_z
    printed[5, 6], printed[5, 7] = -sf * ct * a_z, -cf * st * a_z
    printed[6, 6], printed[6, 7] = q * cf * tt - r * sf * tt, (q * sf + r * cf) / ct ** 2
    printed[7, 6] = -q * sf - r * cf
    printed[8, 6] = (q * cf - r * sf) / ct
    printed[8, 7] = (q * sf + r * cf) * tt / ct  # corrected sign
    assert A_matrix(x, (p, q, r), a_z, 0.0, rotating_frame=False) == pytest.approx(printed,
                                                                                  abs=1e-15)
    extra = A_matrix(x, (p, q, r), a_z) - printed
    psi_dot = (q * sf + r * cf) / ct
    expect = np.zeros((9, 9))
    expect[0, 1], expect[1, 0], expect[3, 4], expect[4, 3] = psi_dot, -psi_dot, psi_dot, -psi_dot
    assert extra == pytest.approx(expect, abs=1e-15)


def test_G_is_the_input_jacobian() -> None:
    rng = np.random.default_rng(1)
    for _ in range(10):
        x, gyro, a_z, V = _random_point(rng)
        G = G_matrix(x)
        u0 = np.array([*gyro, a_z])
        h = 1e-6
        for j in range(4):
            up, um = u0.copy(), u0.copy()
            up[j] += h
            um[j] -= h
            num = (f(x, tuple(up[:3]), up[3], V) - f(x, tuple(um[:3]), um[3], V)) / (2 * h)
            assert G[:, j] == pytest.approx(num, abs=1e-7)


def test_pixel_jacobian_against_complex_step_differentiation() -> None:
    """The seed's forward-difference C₂,₃ against the complex step Im c(x + ih e_i)/h, which is
    exact to rounding (no subtraction), i.e. an autodiff-free analytic reference."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, *_ = _random_point(rng)
        C = numerical_jacobian(lambda xx: c_pixels(xx, F_PX), x, 1e-6)
        exact = np.empty_like(C)
        for i in range(9):
            xc = x.astype(complex)
            xc[i] += 1e-20j
            exact[:, i] = np.imag(c_pixels(xc, F_PX)) / 1e-20
        assert np.abs(exact[:, 3:6]).max() == 0.0 and np.abs(exact[:, 8]).max() == 0.0
        assert C == pytest.approx(exact, rel=1e-4, abs=1e-3)  # px per m or rad


def test_update_is_the_seeds_correction() -> None:
    """filterpy's Joseph-form update equals lines 10–13 of Algorithm 2 for a linear c."""
    rng = np.random.default_rng(3)
    n = 9
    Lr = rng.normal(size=(n, n))
    P = Lr @ Lr.T + n * np.eye(n)
    x = rng.normal(size=n)
    C = rng.normal(size=(2, n))
    R = np.diag([0.5, 2.0])
    y = rng.normal(size=2)
    kf = ContinuousDiscreteEKF(x, P, 1)
    nis = kf.update(y, C @ x, C, R)
    L = P @ C.T @ np.linalg.inv(R + C @ P @ C.T)
    assert kf.x == pytest.approx(x + L @ (y - C @ x), rel=1e-10)
    assert kf.P == pytest.approx((np.eye(n) - L @ C) @ P, rel=1e-9, abs=1e-10)
    nu = y - C @ x
    assert nis == pytest.approx(nu @ np.linalg.solve(R + C @ P @ C.T, nu), rel=1e-10)


def test_propagation_converges_to_the_continuous_solution() -> None:
    """Linear f = Ax: N Euler sub-steps → e^{AT} x₀ and P(T) of Ṗ = AP + PAᵀ + Q (Van Loan),
    with first-order error in 1/N."""
    rng = np.random.default_rng(4)
    n = 4
    A = rng.normal(size=(n, n)) * 0.5
    Q = np.diag(rng.uniform(0.1, 1.0, n))
    x0, P0 = rng.normal(size=n), np.eye(n)
    T = 0.5
    x_ref = expm(A * T) @ x0
    VL = expm(np.block([[-A, Q], [np.zeros((n, n)), A.T]]) * T)
    Phi = VL[n:, n:].T
    P_ref = Phi @ P0 @ Phi.T + Phi @ VL[:n, n:]
    errs = []
    for N in (100, 200):
        kf = ContinuousDiscreteEKF(x0, P0, N)
        kf.propagate(T, lambda x: (A @ x, A, Q))
        errs.append((np.abs(kf.x - x_ref).max(), np.abs(kf.P - P_ref).max()))
    assert errs[1][0] < 2e-3 and errs[1][1] < 2e-2
    assert errs[0][0] / errs[1][0] == pytest.approx(2.0, rel=0.1)
    assert errs[0][1] / errs[1][1] == pytest.approx(2.0, rel=0.1)


def test_heading_innovation_is_wrapped() -> None:
    x0 = np.zeros(9)
    x0[2], x0[PSI] = -6.0, math.pi - 0.01
    ekf = QuadrotorEKF(QuadrotorEkfParams(), x0, np.eye(9) * 0.01)
    # The camera reads π/2 + ψ̃ with ψ̃ = −π + 0.01, i.e. 0.02 rad away across the ±π seam.
    nis = ekf.update_heading(math.pi / 2 + (-math.pi + 0.01) - 2 * math.pi)
    assert nis == pytest.approx(0.02 ** 2 / (0.01 + 0.02 ** 2), rel=1e-6)
    K = 0.01 / (0.01 + 0.02 ** 2)
    assert ekf.x[PSI] == pytest.approx(math.pi - 0.01 + K * 0.02 - 2 * math.pi, rel=1e-9)


def test_bad_parameters() -> None:
    with pytest.raises(ValueError, match="n_substeps"):
        QuadrotorEkfParams(n_substeps=0)
    with pytest.raises(ValueError, match="P0"):
        ContinuousDiscreteEKF(np.zeros(9), np.eye(8), 5)


def test_initial_state_inverts_the_level_measurement_models() -> None:
    x = np.array([0.7, -0.4, -6.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    ex, ey = c_pixels(x, F_PX)
    x0 = initial_state(-x[2], ex, ey, float(c_heading(x)[0]), F_PX)
    assert x0 == pytest.approx(x, abs=1e-12)
    with pytest.raises(ValueError, match="height_m"):
        initial_state(0.0, 0.0, 0.0, 0.0, F_PX)
