"""The eight-rotor plant against hand-derived cases of eqs. (20)–(47)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.params import G, RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import MAIN, wrench_matrix

DT_US = 1000
NO_DRAG = VehicleParams(drag_n_per_m_s=(0.0, 0.0, 0.0))


def stop_rotors(a: Aircraft) -> None:
    a.omega = [0.0] * 8
    a.omega_cmd = [0.0] * 8


def set_thrusts(a: Aircraft, thrusts: dict[int, float]) -> None:
    """Spin rotor i (0-based) at the steady speed ω = √(f/k) of thrust f, command included."""
    for i, f in thrusts.items():
        w = math.sqrt(f / a.k[i])
        a.omega[i] = w
        a.omega_cmd[i] = w


# -- translation ------------------------------------------------------------------------------
def test_free_fall_is_exact_parabola() -> None:
    a = Aircraft(NO_DRAG, RotorParams(), DT_US)
    z0 = 100.0
    a.reset(0, (0.3, -0.2, z0), hover_rotors=False)
    stop_rotors(a)
    g = NO_DRAG.gravity_m_s2
    for n in range(1, 3001):
        a.step()
        t = n * DT_US * 1e-6
        assert a.pos[2] == pytest.approx(z0 - 0.5 * g * t * t, abs=1e-9)
    assert a.vel[2] == pytest.approx(-g * 3.0, abs=1e-9)
    assert a.pos[:2] == [0.3, -0.2]
    assert a.t_us == 3_000_000
    # An accelerometer in free fall feels nothing.
    assert a.specific_force == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert a.euler() == (0.0, 0.0, 0.0)


def test_drag_opposes_motion_with_terminal_velocity() -> None:
    """F_d = −K_d v: a body thrown sideways in zero g decays as exp(−k t / m)."""
    v = VehicleParams(gravity_m_s2=0.0)
    a = Aircraft(v, RotorParams(), DT_US)
    a.reset(0, (0.0, 0.0, 5.0), velocity=(2.0, -1.0, 0.0), hover_rotors=False)
    stop_rotors(a)
    for _ in range(2000):
        a.step()
    m = v.mass_kg
    assert a.vel[0] == pytest.approx(2.0 * math.exp(-0.10 * 2.0 / m), rel=1e-3)
    assert a.vel[1] == pytest.approx(-1.0 * math.exp(-0.10 * 2.0 / m), rel=1e-3)


def test_hover_thrust_balance_holds_position_for_10_s() -> None:
    a = Aircraft(VehicleParams(), RotorParams(), DT_US)
    start = (0.0, 1.4, 0.6)
    a.reset(0, start, hover_rotors=True)
    # The four main rotors share m·g.
    assert sum(a.thrusts()) == pytest.approx(a.mass * G, rel=1e-12)
    assert a.thrusts()[:4] == pytest.approx([a.mass * G / 4] * 4, rel=1e-12)
    for _ in range(10_000):
        a.step()
    assert np.max(np.abs(np.subtract(a.pos, start))) < 1e-9
    assert np.max(np.abs(a.euler())) < 1e-12
    # The accelerometer reads +g along body z when hovering.
    assert a.specific_force == pytest.approx([0.0, 0.0, G], rel=1e-12, abs=1e-12)


def test_ground_contact_lands_and_stays_at_zero() -> None:
    a = Aircraft(VehicleParams(), RotorParams(), DT_US)
    a.reset(0, (0.0, 0.0, 0.05), hover_rotors=False)
    assert not a.on_ground
    zs = []
    for _ in range(1000):
        a.step()
        zs.append(a.pos[2])
    assert min(zs) >= 0.0
    assert a.pos[2] == 0.0
    assert a.vel == [0.0, 0.0, 0.0]
    assert a.on_ground
    # It hits after √(2 h / g) ≈ 0.101 s and never bounces back up.
    first = next(i for i, z in enumerate(zs) if z == 0.0)
    assert (first + 1) * 1e-3 == pytest.approx(math.sqrt(2 * 0.05 / G), abs=2e-3)
    assert all(z == 0.0 for z in zs[first:])


def test_takeoff_from_the_ground_with_full_thrust() -> None:
    a = Aircraft(VehicleParams(), RotorParams(), DT_US)
    a.reset(0, (0.0, 0.0, 0.0), hover_rotors=False)
    assert a.on_ground
    for i in MAIN:
        a.set_pwm(i, 2000)
    for _ in range(500):
        a.step()
    assert a.pos[2] > 0.1
    assert not a.on_ground


# -- rotation -------------------------------------------------------------------------------
def test_pure_yaw_torque_gives_constant_yaw_acceleration() -> None:
    v = VehicleParams(friction_nm_per_rad_s=(0.0, 0.0, 0.0))
    r = RotorParams()
    a = Aircraft(v, r, DT_US)
    a.reset(0, (0.0, 0.0, 10.0), hover_rotors=False)
    f = a.mass * v.gravity_m_s2 / 4
    delta = 0.05
    set_thrusts(a, {0: f + delta, 1: f - delta, 2: f + delta, 3: f - delta})
    tau_z = r.main_torque_ratio_m * 4 * delta  # τ_ψ = τ_M1 − τ_M2 + τ_M3 − τ_M4
    alpha = tau_z / a.Jz
    for n in range(1, 501):
        a.step()
        t = n * 1e-3
        if n % 100 == 0 and n >= 200:  # the first-order step adds a relative 1/n to ψ
            psi = a.euler()[0]
            assert psi == pytest.approx(0.5 * alpha * t * t, rel=0.01)
            assert a.rates[2] == pytest.approx(alpha * t, rel=1e-9)
    # Only yaw: no roll, pitch or climb.
    _, theta, phi = a.euler()
    assert abs(theta) < 1e-12 and abs(phi) < 1e-12
    assert a.rates[0] == 0.0 and a.rates[1] == 0.0
    assert a.pos[2] == pytest.approx(10.0, abs=1e-9)


@pytest.mark.parametrize("omega0", [(0.3, 2.0, 0.2), (1.0, -0.5, 0.8)],
                         ids=["intermediate-axis", "three-axis"])
def test_torque_free_tumble_conserves_momentum_and_energy(omega0: tuple) -> None:
    v = VehicleParams(friction_nm_per_rad_s=(0.0, 0.0, 0.0), drag_n_per_m_s=(0.0, 0.0, 0.0),
                      gravity_m_s2=0.0)
    a = Aircraft(v, RotorParams(rotor_inertia_kg_m2=0.0), DT_US)
    a.reset(0, (0.0, 0.0, 10.0), hover_rotors=False)
    stop_rotors(a)
    a.rates = list(omega0)
    J = np.diag([a.Jx, a.Jy, a.Jz])

    def momentum() -> np.ndarray:
        return np.asarray(a.rotation()) @ J @ np.asarray(a.rates)

    def energy() -> float:
        w = np.asarray(a.rates)
        return 0.5 * float(w @ J @ w)

    h0, e0 = momentum(), energy()
    worst_h = worst_e = 0.0
    for n in range(10_000):
        a.step()
        if n % 100 == 99:
            worst_h = max(worst_h, float(np.linalg.norm(momentum() - h0) / np.linalg.norm(h0)))
            worst_e = max(worst_e, abs(energy() / e0 - 1.0))
    assert worst_h < 1e-3
    assert worst_e < 1e-3
    # The body really tumbled (the rates moved), and the attitude stayed a rotation.
    assert np.linalg.norm(np.subtract(a.rates, omega0)) > 0.1
    assert np.linalg.norm(a.q) == pytest.approx(1.0, abs=1e-12)


def test_gyroscopic_torque_of_spinning_rotors_couples_roll_into_pitch() -> None:
    """τ_g = Ω × H: with unbalanced main-rotor spin, a roll rate induces a pitch rate."""
    v = VehicleParams(friction_nm_per_rad_s=(0.0, 0.0, 0.0), gravity_m_s2=0.0)
    r = RotorParams()
    a = Aircraft(v, r, DT_US)
    a.reset(0, (0.0, 0.0, 10.0), hover_rotors=False)
    stop_rotors(a)
    # M1 and M3 (reaction sign +1) at 500 rad/s: their thrust moments cancel, their angular
    # momentum adds up, H = −J_r (ω1 + ω3) e_z.
    a.omega[0] = a.omega_cmd[0] = 500.0
    a.omega[2] = a.omega_cmd[2] = 500.0
    a.rates = [0.2, 0.0, 0.0]
    a.step()
    hz = -r.rotor_inertia_kg_m2 * 1000.0
    # J_y q̇ = −(Ω × H)_y = p·h_z (the r·p(J_x − J_z) term vanishes with r = 0).
    # Midpoint rule: p itself moves (by ~1e-6) within the step, hence the tolerances.
    assert a.rates[1] == pytest.approx(0.2 * hz / a.Jy * 1e-3, rel=1e-3)
    assert a.rates[0] == pytest.approx(0.2, rel=1e-5)


# -- inertia and mass ----------------------------------------------------------------------
def test_inertia_matches_eqs_39_to_43_by_hand() -> None:
    p = VehicleParams()
    mc, rc, lc = 0.20, 0.006, 0.25
    l = 2 * lc
    # (39) the cross
    icx = icy = 3 / 4 * mc * rc**2 + 1 / 12 * mc * l**2
    icz = 1 / 2 * mc * rc**2 + 1 / 6 * mc * l**2
    # (40) M1, M3 on x; (41) M2, M4 on y
    mm, rm, hm = 0.065, 0.014, 0.028
    m13x = 1 / 4 * mm * rm**2 + 1 / 3 * mm * hm**2
    m13y = 1 / 4 * mm * rm**2 + 1 / 3 * mm * hm**2 + mm * lc**2
    m13z = 1 / 2 * mm * rm**2 + mm * lc**2
    m24x, m24y, m24z = m13y, m13x, m13z
    # (42) lateral motors
    ma, ra, ha, la = 0.035, 0.011, 0.020, 0.32
    delta = 1 / 4 * ma * ra**2 + 1 / 3 * ma * ha**2 + ma * la**2
    axial = 1 / 2 * ma * ra**2
    m5x = m7x = m6y = m8y = axial
    m5y = m7y = m6x = m8x = delta
    m5z = m6z = m7z = m8z = delta
    # (43) battery box
    mb, ba, bw, bh, l0 = 0.38, 0.12, 0.08, 0.04, 0.04
    ibx = mb * (bw**2 + bh**2) / 12 + mb * l0**2
    iby = mb * (ba**2 + bh**2) / 12 + mb * l0**2
    ibz = mb * (bw**2 + ba**2) / 12
    ix = icx + 2 * m13x + 2 * m24x + m5x + m6x + m7x + m8x + ibx
    iy = icy + 2 * m13y + 2 * m24y + m5y + m6y + m7y + m8y + iby
    iz = icz + 2 * m13z + 2 * m24z + m5z + m6z + m7z + m8z + ibz
    assert p.inertia() == pytest.approx((ix, iy, iz), rel=1e-12)
    # The documented values (docs/architecture.md, "Mass and inertia").
    assert p.inertia() == pytest.approx((0.0204, 0.0207, 0.0396), abs=5e-5)
    a = Aircraft(p, RotorParams(), DT_US)
    assert (a.Jx, a.Jy, a.Jz) == p.inertia()


def test_mass_is_the_sum_of_components() -> None:
    p = VehicleParams()
    assert p.mass_kg == pytest.approx(0.20 + 4 * 0.065 + 4 * 0.035 + 0.38, rel=1e-12)
    assert p.mass_kg == pytest.approx(0.98, rel=1e-12)
    heavier = VehicleParams(battery_mass_kg=0.5)
    assert heavier.mass_kg - p.mass_kg == pytest.approx(0.12, rel=1e-9)
    assert Aircraft(heavier, RotorParams(), DT_US).mass == heavier.mass_kg


# -- the rotors' wrench -----------------------------------------------------------------------
def test_wrench_lateral_forces_follow_eqs_27_28() -> None:
    W = wrench_matrix(VehicleParams(), RotorParams())
    rng = np.random.default_rng(0)
    for _ in range(100):
        f = np.zeros(8)
        f[4:] = rng.uniform(0.0, 2.0, 4)
        force = W[:3] @ f
        assert force[0] == pytest.approx(f[4] - f[6], abs=1e-12)  # u_x = f5 − f7 (27)
        assert force[1] == pytest.approx(f[7] - f[5], abs=1e-12)  # u_y = f8 − f6 (28)
    # The main rotors push along body z only.
    np.testing.assert_array_equal(W[:3, :4], np.array([[0] * 4, [0] * 4, [1] * 4]))


def test_wrench_main_rotor_moments_and_reaction_torques() -> None:
    v, r = VehicleParams(), RotorParams()
    W = wrench_matrix(v, r)
    lc, kr = v.arm_length_m, r.main_torque_ratio_m
    # r × (0, 0, f) at M1 (front), M2 (right), M3 (rear), M4 (left); yaw + − + − (τ_ψ).
    expected = np.array([[0.0, -lc, kr], [-lc, 0.0, -kr], [0.0, lc, kr], [lc, 0.0, -kr]]).T
    np.testing.assert_allclose(W[3:, :4], expected, atol=1e-15)


def test_wrench_extra_lift_on_the_neighbouring_main_rotor_eq_36() -> None:
    v0 = VehicleParams(extra_lift_slope=0.0)
    v = VehicleParams()
    r = RotorParams()
    b, lc = v.extra_lift_slope, v.arm_length_m
    dW = wrench_matrix(v, r) - wrench_matrix(v0, r)
    # f9 = b f5 on M1 (front), f10 = b f6 on M2 (right), f11 = b f7 on M3, f12 = b f8 on M4,
    # each a vertical force b·f at that main rotor, with its moment r × (0, 0, b f).
    expected = b * np.array([
        [0, 0, 1, 0.0, -lc, 0],  # M5 → M1 at (lc, 0, 0)
        [0, 0, 1, -lc, 0.0, 0],  # M6 → M2 at (0, −lc, 0)
        [0, 0, 1, 0.0, lc, 0],  # M7 → M3 at (−lc, 0, 0)
        [0, 0, 1, lc, 0.0, 0],  # M8 → M4 at (0, lc, 0)
    ]).T
    np.testing.assert_allclose(dW[:, 4:], expected, atol=1e-15)
    np.testing.assert_array_equal(dW[:, :4], 0.0)
    assert b == 0.64
    # In flight: 1 N on M5 alone adds b N of lift.
    a = Aircraft(VehicleParams(gravity_m_s2=0.0, drag_n_per_m_s=(0, 0, 0)), r, DT_US)
    a.reset(0, (0.0, 0.0, 10.0), hover_rotors=False)
    stop_rotors(a)
    set_thrusts(a, {4: 1.0})
    a.step()
    assert a.specific_force[0] == pytest.approx(1.0 / a.mass, rel=1e-9)
    assert a.specific_force[2] == pytest.approx(b / a.mass, rel=1e-9)


# -- motors ------------------------------------------------------------------------------------
def test_pwm_is_saturated_to_1000_2000() -> None:
    a = Aircraft(VehicleParams(), RotorParams(), DT_US)
    a.set_pwm(0, 2500)
    assert a.pwm[0] == 2000
    assert a.omega_cmd[0] == RotorParams().main_max_speed_rad_s
    a.set_pwm(0, 500)
    assert a.pwm[0] == 1000
    assert a.omega_cmd[0] == 0.0
    a.set_pwm(5, 1500)
    assert a.pwm[5] == 1500
    assert a.omega_cmd[5] == pytest.approx(RotorParams().lateral_max_speed_rad_s / 2)


@pytest.mark.parametrize("index, tau_s", [(0, 0.05), (6, 0.04)], ids=["main", "lateral"])
def test_motor_lag_reaches_63_percent_in_one_time_constant(index: int, tau_s: float) -> None:
    a = Aircraft(VehicleParams(), RotorParams(), DT_US)
    a.reset(0, (0.0, 0.0, 10.0), hover_rotors=False)
    a.set_pwm(index, 1800)
    target = a.omega_cmd[index]
    assert a.omega[index] == 0.0
    n = 0
    while a.omega[index] < (1 - math.exp(-1)) * target:
        a.step()
        n += 1
        assert n < 1000
    assert abs(n - round(tau_s / 1e-3)) <= 1
    # Thrust follows f = k ω².
    assert a.thrusts()[index] == pytest.approx(a.k[index] * a.omega[index] ** 2)


def test_invalid_plant_parameters_are_rejected() -> None:
    with pytest.raises(ValueError):
        Aircraft(VehicleParams(), RotorParams(), 0)
    with pytest.raises(ValueError, match="arm"):
        VehicleParams(arm_length_m=0.0)
    with pytest.raises(ValueError, match="cross_mass_kg"):
        VehicleParams(cross_mass_kg=-1.0)
    with pytest.raises(ValueError, match="pwm"):
        RotorParams(pwm_min_us=2000, pwm_max_us=1000)


@pytest.mark.parametrize("field", ["drag_n_per_m_s", "friction_nm_per_rad_s"])
def test_negative_drag_or_friction_is_rejected(field: str) -> None:
    """Drag and friction must oppose motion (k ≥ 0): a negative entry injects energy."""
    with pytest.raises(ValueError, match=field):
        VehicleParams(**{field: (-0.1, 0.1, 0.15)})
