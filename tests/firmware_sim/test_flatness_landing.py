"""Seed 003 chapter 5: the flatness controller's pole placement, inversion and descent.

The plant here is written independently of the controller: the outer system (5.5) with h = 0,
p̈ = g e3 − (T/m) R(Θ) e3 with R built from elementary rotations, and the inner chains
Θ⁽³⁾ = V_Θ, Ṫ = u_T of §6.2. The closed-loop linearisation is taken by central differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.control.flatness_landing import (
    DescentPlan,
    FlatnessGains,
    FlatReference,
    G,
    InnerOuterState,
    _phi_jets,
    descent_reference,
    flat_inversion,
    landing_control,
)
from firmware_sim.control.taylor_jet import Jet, asin, atan2, sin_cos, sqrt

M = 4.9  # the seed's helicopter mass (Appendix B)


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def plant_accel(theta, T):
    R = _rz(theta[2]) @ _ry(theta[1]) @ _rx(theta[0])  # R = e^{ê3ψ} e^{ê2θ} e^{ê1φ} (§5)
    return np.array([0, 0, G]) - (T / M) * R @ np.array([0, 0, 1.0])


def closed_loop(x, ref, feedforward, gains=None):
    st = InnerOuterState(x[0:3], x[3:6], x[6:9], x[9:12], x[12:15], float(x[15]))
    cmd = landing_control(st, ref, M, gains=gains, feedforward=feedforward)
    return np.concatenate([x[3:6], plant_accel(x[6:9], x[15]), x[9:12], x[12:15],
                           cmd.theta_jerk, [cmd.thrust_rate]])


def hover_linearisation(feedforward, psi=0.4, gains=None):
    ref = FlatReference(p=np.zeros((6, 3)), psi=np.array([psi, 0, 0, 0]))
    ref.p[0] = [0.3, -0.2, -2.0]
    x0 = np.zeros(16)
    x0[0:3] = ref.p[0]
    x0[8] = psi
    x0[15] = M * G
    assert np.abs(closed_loop(x0, ref, feedforward, gains)).max() < 1e-9  # an equilibrium
    J = np.zeros((16, 16))
    h = 1e-6
    for i in range(16):
        e = np.zeros(16)
        e[i] = h
        J[:, i] = (closed_loop(x0 + e, ref, feedforward, gains)
                   - closed_loop(x0 - e, ref, feedforward, gains)) / (2 * h)
    return np.linalg.eigvals(J)


def _match(ev, expected, tol):
    ev = list(ev)
    for z in expected:
        i = int(np.argmin([abs(e - z) for e in ev]))
        assert abs(ev[i] - z) < tol, (z, ev)
        ev.pop(i)
    assert not ev


def test_gains_from_the_seeds_poles():
    g = FlatnessGains()
    assert g.k_v == pytest.approx(-2.45)
    assert g.k_p == pytest.approx(-0.9)
    c0, c1, c2 = g.attitude_coeffs
    roots = np.roots([1, c2, c1, c0])
    _match(roots, [-10, -7 + 7.1414j, -7 - 7.1414j], 1e-9)


def test_closed_loop_linearisation_has_exactly_the_designed_poles():
    design = [-2, -0.45] * 3 + [-10, -7 + 7.1414j, -7 - 7.1414j] * 3 + [-5]
    _match(hover_linearisation(feedforward=True), design, 1e-5)
    other = FlatnessGains(outer_poles=(-1.0, -0.7), attitude_poles=(-12, -8, -6),
                          thrust_pole=-3.0)
    _match(hover_linearisation(True, psi=-1.2, gains=other),
           [-1, -0.7] * 3 + [-12, -8, -6] * 3 + [-3], 1e-5)


def test_without_feedforward_the_poles_move_as_derived():
    """Regulating Θ → Θ_d as if Θ_d were constant (§5.4): per horizontal axis
    s²(s³ + 24s² + 240s + 1000) + 1000(2.45 s + 0.9), vertical s²(s + 5) + 5(2.45 s + 0.9),
    yaw the attitude poles (docs/seed003_landing.md)."""
    ev = hover_linearisation(feedforward=False)
    horiz = np.roots([1, 24, 240, 1000, 2450, 900])
    vert = np.roots([1, 5, 12.25, 4.5])
    # (two identical horizontal blocks: the repeated roots cost the difference quotient accuracy)
    _match(ev, list(horiz) * 2 + list(vert) + [-10, -7 + 7.1414j, -7 - 7.1414j], 1e-4)
    assert np.all(ev.real < 0)


def test_flat_inversion_reproduces_the_acceleration():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a = np.array([rng.normal(0, 3), rng.normal(0, 3), rng.uniform(-5, 5)])
        psi = rng.uniform(-3, 3)
        theta, T = flat_inversion(a, psi, M)
        assert theta[2] == psi
        assert T > 0
        assert np.abs(plant_accel(theta, T) - a).max() < 1e-9
    with pytest.raises(ValueError, match="free fall"):
        flat_inversion([0, 0, G], 0.0, M)


def test_jets_match_finite_differences():
    """Derivatives of Φ(v_p(t), ψ(t)) by jets against a 9-point central difference."""
    def vp(t):
        return np.array([0.8 * math.sin(1.3 * t), -0.5 * math.cos(0.7 * t) + 0.3 * t,
                         1.5 * math.sin(0.4 * t + 0.2)])

    def psi(t):
        return 0.4 + 0.3 * math.sin(0.9 * t)

    t0, h = 0.7, 2e-3
    fd = np.array([[*flat_inversion(vp(t0 + k * h), psi(t0 + k * h), M)[0],
                    flat_inversion(vp(t0 + k * h), psi(t0 + k * h), M)[1]] for k in range(-4, 5)])
    # derivatives of the vp, psi signals themselves by jets of sin/cos
    tj = Jet([t0, 1.0, 0.0, 0.0])
    s13, _ = sin_cos(tj * 1.3)
    _, c07 = sin_cos(tj * 0.7)
    s04, _ = sin_cos(tj * 0.4 + 0.2)
    s09, _ = sin_cos(tj * 0.9)
    vj = [s13 * 0.8, c07 * -0.5 + tj * 0.3, s04 * 1.5]
    pj = s09 * 0.3 + 0.4
    ang, T = _phi_jets(vj, pj, M, G)
    jets = [ang[0].derivatives(), ang[1].derivatives(), ang[2].derivatives(), T.derivatives()]
    w1 = np.array([1, -8, 0, 8, -1]) / 12  # stencils on k = −2..2 (×h⁻ⁿ)
    w2 = np.array([-1, 16, -30, 16, -1]) / 12
    w3 = np.array([1, -8, 13, 0, -13, 8, -1]) / 8  # k = −3..3
    for col in range(4):
        f = fd[:, col]
        assert jets[col][0] == pytest.approx(f[4], abs=1e-12)
        assert jets[col][1] == pytest.approx((w1 @ f[2:7]) / h, abs=1e-6)
        assert jets[col][2] == pytest.approx((w2 @ f[2:7]) / h**2, abs=1e-4)
        assert jets[col][3] == pytest.approx((w3 @ f[1:8]) / h**3, abs=2e-3)


def test_descent_reference_is_smooth_and_touches_down_at_the_chosen_speed():
    plan = DescentPlan(start=(2.0, 1.0, -6.0), psi_start=0.4, psi_pad=0.0, hover_height=1.0,
                       t_approach=10.0, t_hold=2.0, t_descent=6.0, touchdown_speed=0.2)
    for tb in (plan.t_approach, plan.t_approach + plan.t_hold, plan.touchdown_time):
        a, b = descent_reference(plan, tb - 1e-9), descent_reference(plan, tb + 1e-9)
        assert np.abs(a.p[:5] - b.p[:5]).max() < 1e-6  # continuous up to the 4th derivative
        assert np.abs(a.psi[:3] - b.psi[:3]).max() < 1e-6
    td = descent_reference(plan, plan.touchdown_time)
    assert np.abs(td.p[0] - [0, 0, 0]).max() < 1e-9
    assert td.p[1, 2] == pytest.approx(0.2)
    assert descent_reference(plan, 0.0).p[0] == pytest.approx([2, 1, -6])
    # the derivatives are those of the position (finite differences)
    for t in (3.3, 14.1):
        h = 1e-5
        r, rp, rm = (descent_reference(plan, t + d) for d in (0, h, -h))
        for k in range(4):
            assert np.abs((rp.p[k] - rm.p[k]) / (2 * h) - r.p[k + 1]).max() < 1e-5
    z = [descent_reference(plan, t).p[0, 2] for t in np.linspace(12.0, 18.0, 200)]
    assert np.all(np.diff(z) >= 0)  # a monotone descent, no overshoot below the pad
    with pytest.raises(ValueError, match="t_descent"):
        DescentPlan(start=(0, 0, -5), t_descent=0.0)


def _simulate(reference, x0, feedforward, t_end, dt=0.02, sub=2):
    """Sampled control at 1/dt (50 Hz), the plant integrated by RK4 with the input held."""
    x = x0.copy()
    log = []
    t = 0.0
    while t < t_end:
        ref = reference(t)
        st = InnerOuterState(x[0:3], x[3:6], x[6:9], x[9:12], x[12:15], float(x[15]))
        cmd = landing_control(st, ref, M, feedforward=feedforward)
        u = np.concatenate([cmd.theta_jerk, [cmd.thrust_rate]])

        def f(y, u=u):
            return np.concatenate([y[3:6], plant_accel(y[6:9], y[15]), y[9:12], y[12:15], u])

        h = dt / sub
        for _ in range(sub):
            k1 = f(x)
            k2 = f(x + 0.5 * h * k1)
            k3 = f(x + 0.5 * h * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
        log.append((t, x.copy(), reference(t).p[0], cmd))
        if x[2] >= 0.0:  # touchdown on the pad (z down, pad at 0)
            break
    return log


@pytest.mark.parametrize("feedforward", [True, False])
def test_lands_from_the_seeds_start_with_ideal_state_feedback(feedforward):
    """(2, 1, 5) m from the hover point above the pad, heading 0.4 rad (§6.2), at rest."""
    plan = DescentPlan(start=(2.0, 1.0, -6.0), psi_start=0.4, psi_pad=0.0, hover_height=1.0,
                       t_approach=10.0, t_hold=2.0, t_descent=6.0, touchdown_speed=0.2)
    x0 = np.zeros(16)
    x0[0:3] = plan.start
    x0[8] = 0.4
    x0[15] = M * G
    log = _simulate(lambda t: descent_reference(plan, t), x0, feedforward, t_end=20.0)
    t_td, x_td, _, _ = log[-1]
    err = max(np.linalg.norm(x[0:3] - pd) for _, x, pd, _ in log)
    assert x_td[2] >= 0.0, "no touchdown"
    assert abs(t_td - plan.touchdown_time) < 0.1
    assert np.linalg.norm(x_td[0:2]) < (0.005 if feedforward else 0.01)
    assert x_td[5] == pytest.approx(0.2, abs=0.01 if feedforward else 0.02)
    # measured: 0.3 mm with the feed-forward, 49 mm without (at 50 Hz)
    assert err < (0.005 if feedforward else 0.1)
    if feedforward:  # the exported Θ̇_d, Ṫ_Md are the time derivatives along the flight
        cmds = [c for *_, c in log]
        for k in range(5, len(cmds) - 5, 50):
            fd = (cmds[k + 1].theta_d - cmds[k - 1].theta_d) / 0.04
            assert np.abs(fd - cmds[k].theta_d_dot).max() < 1e-4  # of up to 0.1 rad/s
            fdT = (cmds[k + 1].thrust_d - cmds[k - 1].thrust_d) / 0.04
            assert abs(fdT - cmds[k].thrust_d_rate) < 2e-3  # of up to 1.9 N/s


def test_regulation_to_the_hover_point_from_five_metres_converges():
    """The seed's own §6.2 scenario: a fixed desired point, the vehicle starting (2, 1, 5) m
    away (5 m higher) with heading 0.4 rad — a large initial error, no trajectory."""
    ref = FlatReference(p=np.zeros((6, 3)), psi=np.zeros(4))
    ref.p[0] = [0.0, 0.0, -1.0]
    x0 = np.zeros(16)
    x0[0:3] = [2.0, 1.0, -6.0]
    x0[8] = 0.4
    x0[15] = M * G
    log = _simulate(lambda t: ref, x0, True, t_end=20.0)
    tilt = max(math.degrees(math.acos(math.cos(x[6]) * math.cos(x[7]))) for _, x, _, _ in log)
    thrust = [x[15] for _, x, _, _ in log]
    err = [np.linalg.norm(x[0:3] - pd) for _, x, pd, _ in log]
    assert err[-1] < 0.01 and abs(log[-1][1][8]) < 1e-3  # at the hover point, heading 0
    assert np.all(np.diff(err[int(3.0 / 0.02):]) < 1e-6)  # monotone after the first 3 s
    assert tilt < 30.0 and min(thrust) > 0.0


def test_jet_arithmetic_against_known_series():
    t = Jet([0.0, 1.0, 0.0, 0.0])
    assert (1.0 / (1.0 - t)).c == pytest.approx([1, 1, 1, 1])  # geometric series
    assert sqrt(1.0 + t).c == pytest.approx([1, 0.5, -0.125, 0.0625])  # binomial
    s, c = sin_cos(t)
    assert s.c == pytest.approx([0, 1, 0, -1 / 6]) and c.c == pytest.approx([1, 0, -0.5, 0])
    assert asin(t).c == pytest.approx([0, 1, 0, 1 / 6])
    assert atan2(t, 1.0 + 0.0 * t).c == pytest.approx([0, 1, 0, -1 / 3])  # atan t
    assert Jet.from_derivatives([1.0, 2.0, 6.0, 24.0]).c == pytest.approx([1, 2, 3, 4])
