"""Seed 001's dynamics (14) — the Euler–Lagrange equation of its Lagrangian (10) — against the
Newton–Euler plant the project flies (seed 002's (16)–(19), `firmware_sim.vehicle.quadrotor`).

(10): L = ½ m|ẋ|² + ½ ʳωᵀ Î ʳω − m g h, with ʳω = G(θ) θ̇. Its Euler–Lagrange equation,
with the generalized forces Vᵀu of (11) (the thrust turned into the world, the body torque
through Gᵀ) and the damping, is (14):

    [[m I, 0], [0, H]] [ẍ; θ̈] + [0; Ḣ θ̇ − ½ ∂(θ̇ᵀ H θ̇)/∂θ] − [m g; 0] + [b1; Gᵀ b2] = Vᵀ u,

H = Gᵀ Î G; the seed writes the velocity term as ½Ḣθ̇ + Sθ̇ with S skew-symmetric, the same
vector. It is written here in the plant's coordinates (NED, body FRD, Z–Y–X angles, so G is
that convention's body-rate map; the seed's own (1) and (3) disagree on theirs, see the
notes), and evaluated with nothing of the plant but its parameters: Ḣ and ∂/∂θ by central
differences. The plant's accelerations at random states must match it. b2 acts on the body
rates, b2 = c2 ω + d2 Q(ω) ω (docs/seed001_ibvs.md §2), hence Gᵀ b2.
"""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_mixing import wrench
from firmware_sim.vehicle.quadrotor_params import ozawa_chaumette

H_FD = 1e-6


def G(eta: np.ndarray) -> np.ndarray:
    """ω = G(η) η̇ for Z–Y–X angles η = (φ, θ, ψ), body rates (p, q, r)."""
    phi, theta, _ = eta
    return np.array([[1.0, 0.0, -np.sin(theta)],
                     [0.0, np.cos(phi), np.sin(phi) * np.cos(theta)],
                     [0.0, -np.sin(phi), np.cos(phi) * np.cos(theta)]])


def R_b_to_ned(eta: np.ndarray) -> np.ndarray:
    phi, theta, psi = eta
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    ct, st = np.cos(theta), np.sin(theta)
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    return Rz @ Ry @ Rx


def lagrangian_accelerations(p, eta, p_dot, eta_dot, F, tau, params):
    """(ẍ, η̈) of (14) in NED / FRD."""
    m, g = params.mass_kg, params.gravity_m_s2
    J = np.diag(params.inertia_kg_m2)

    def H(e):
        Ge = G(e)
        return Ge.T @ J @ Ge

    H_dot = sum((H(eta + H_FD * np.eye(3)[i]) - H(eta - H_FD * np.eye(3)[i])) / (2 * H_FD)
                * eta_dot[i] for i in range(3))
    dT_deta = np.array([(eta_dot @ H(eta + H_FD * np.eye(3)[i]) @ eta_dot
                         - eta_dot @ H(eta - H_FD * np.eye(3)[i]) @ eta_dot) / (2 * H_FD)
                        for i in range(3)])
    omega = G(eta) @ eta_dot
    b1 = (params.drag_c1 + params.drag_d1 * np.abs(p_dot)) * p_dot
    b2 = (params.drag_c2 + params.drag_d2 * np.abs(omega)) * omega
    force = R_b_to_ned(eta) @ np.array([0.0, 0.0, -F]) + np.array([0.0, 0.0, m * g]) - b1
    x_dd = force / m
    eta_dd = np.linalg.solve(H(eta), G(eta).T @ (np.asarray(tau) - b2) - H_dot @ eta_dot
                             + 0.5 * dT_deta)
    return x_dd, eta_dd


@pytest.mark.parametrize("seed", range(6))
def test_newton_euler_plant_agrees_with_the_lagrangian_form_14(seed):
    rng = np.random.default_rng(seed)
    params = ozawa_chaumette(d1=100.0, d2=0.5, c1=4.0, c2=2e-3)
    q = Quadrotor(params, 1000)
    eta = rng.uniform(-0.6, 0.6, 3)
    v_body = rng.uniform(-1.0, 1.0, 3)
    omega = rng.uniform(-2.0, 2.0, 3)
    delta = tuple(rng.uniform(0.1, 0.9, 4))
    x = [0.3, -0.2, -1.5, *v_body, *eta, *omega]
    d = q._deriv(x, *delta)  # the plant's ẋ: NED velocity, body accel., Euler rates, ω̇
    R = R_b_to_ned(eta)
    p_dot = np.array(d[0:3])
    np.testing.assert_allclose(p_dot, R @ v_body, rtol=1e-12, atol=1e-12)
    a_world = R @ (np.array(d[3:6]) + np.cross(omega, v_body))
    eta_dot = np.array(d[6:9])
    np.testing.assert_allclose(G(eta) @ eta_dot, omega, rtol=1e-12, atol=1e-12)
    omega_dot = np.array(d[9:12])
    G_dot = sum((G(eta + H_FD * np.eye(3)[i]) - G(eta - H_FD * np.eye(3)[i])) / (2 * H_FD)
                * eta_dot[i] for i in range(3))
    eta_dd = np.linalg.solve(G(eta), omega_dot - G_dot @ eta_dot)
    F, *tau = wrench(delta, params)
    x_dd_L, eta_dd_L = lagrangian_accelerations(np.zeros(3), eta, p_dot, eta_dot, F, tau, params)
    np.testing.assert_allclose(a_world, x_dd_L, rtol=1e-6, atol=1e-6 * np.abs(x_dd_L).max())
    np.testing.assert_allclose(eta_dd, eta_dd_L, rtol=1e-6, atol=1e-6 * np.abs(eta_dd_L).max())
