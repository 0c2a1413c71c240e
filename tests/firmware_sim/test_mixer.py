"""MCU1's mixer inverts the rotors' wrench; MCU2's lateral pairs push one way each."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.control.lateral_thrust import lateral_thrusts
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import motor_maps, wrench_matrix

ROWS = [2, 3, 4, 5]  # F_z, τ_x, τ_y, τ_z


@pytest.fixture(scope="module")
def plant() -> tuple[np.ndarray, list]:
    r = RotorParams()
    return wrench_matrix(VehicleParams(), r), motor_maps(r)


def test_mixer_reproduces_the_wanted_wrench(plant) -> None:
    W, maps = plant
    mixer = MainRotorMixer(W, maps)
    rng = np.random.default_rng(2009)
    for _ in range(500):
        # A wrench the four main motors can make: draw the thrusts, then the lateral forces.
        f_main = rng.uniform(0.3, 4.7, 4)
        u_x, u_y = rng.uniform(-1.5, 1.5, 2)
        f_lat = np.array(lateral_thrusts(float(u_x), float(u_y)))
        wanted = W[ROWS] @ np.concatenate([f_main, f_lat])
        fz, tau = float(wanted[0]), (float(wanted[1]), float(wanted[2]), float(wanted[3]))
        got = mixer.thrusts(fz, tau, tuple(f_lat))
        achieved = W @ np.concatenate([got, f_lat])
        np.testing.assert_allclose(achieved[ROWS], wanted, atol=1e-9, rtol=0)
        np.testing.assert_allclose(got, f_main, atol=1e-9, rtol=0)
        # The lateral force the plant feels is MCU2's (u_x, u_y): the mixer does not touch it.
        assert achieved[0] == pytest.approx(u_x, abs=1e-12)
        assert achieved[1] == pytest.approx(u_y, abs=1e-12)


def test_mixer_hover_is_four_equal_quarters(plant) -> None:
    W, maps = plant
    mixer = MainRotorMixer(W, maps)
    weight = VehicleParams().mass_kg * VehicleParams().gravity_m_s2
    f = mixer.thrusts(weight, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(f, [weight / 4] * 4, rtol=1e-12)
    # A lateral push forward (M5) lifts M1 by b·f5: the mixer takes it off M1 and re-trims.
    f5 = 1.0
    f2 = mixer.thrusts(weight, (0.0, 0.0, 0.0), (f5, 0.0, 0.0, 0.0))
    ach = W @ np.concatenate([f2, [f5, 0, 0, 0]])
    assert ach[2] == pytest.approx(weight, abs=1e-12)
    np.testing.assert_allclose(ach[3:], 0.0, atol=1e-12)


def test_mixer_clips_to_the_motor_range(plant) -> None:
    W, maps = plant
    mixer = MainRotorMixer(W, maps)
    f = mixer.thrusts(100.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    np.testing.assert_array_equal(f, [maps[0].max_thrust_n] * 4)
    f = mixer.thrusts(1.0, (5.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    assert f.min() == 0.0 and f.max() <= maps[0].max_thrust_n
    assert mixer.pwm(np.array([0.0, 5.0, 1.25, 100.0])) == [1000, 2000, 1500, 2000]


def test_lateral_thrusts_realise_u_with_one_way_pairs() -> None:
    rng = np.random.default_rng(5)
    cases = [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 0.7), (0.0, -0.7)]
    cases += [tuple(float(c) for c in rng.uniform(-2, 2, 2)) for _ in range(500)]
    for u_x, u_y in cases:
        f5, f6, f7, f8 = lateral_thrusts(u_x, u_y)
        assert f5 - f7 == pytest.approx(u_x, abs=1e-15)  # (27)
        assert f8 - f6 == pytest.approx(u_y, abs=1e-15)  # (28), the documented u_y sign
        assert min(f5, f6, f7, f8) >= 0.0  # a rotor only pushes
        assert f5 == 0.0 or f7 == 0.0  # one rotor of each pair is off
        assert f6 == 0.0 or f8 == 0.0
    assert lateral_thrusts(0.5, -0.25) == (0.5, 0.25, 0.0, 0.0)


def test_lateral_thrusts_through_the_wrench_give_u(plant) -> None:
    W, _ = plant
    for u_x, u_y in [(0.8, -0.3), (-1.1, 0.4), (0.0, 1.9)]:
        f = np.concatenate([np.zeros(4), lateral_thrusts(u_x, u_y)])
        force = W[:3] @ f
        assert force[:2] == pytest.approx([u_x, u_y], abs=1e-12)


@pytest.mark.parametrize("index", [0, 4], ids=["main", "lateral"])
def test_pwm_for_thrust_maps_back_within_one_pwm_us(index: int) -> None:
    m = motor_maps(RotorParams())[index]

    def thrust_of(pwm: float) -> float:
        return m.thrust_from_speed(m.speed_from_pwm(pwm))

    for f in np.linspace(0.0, m.max_thrust_n, 2001):
        p = m.pwm_for_thrust(float(f))
        assert isinstance(p, int)
        assert 1000 <= p <= 2000
        # The exact (continuous) pulse for f: f = f_max·((p − 1000)/1000)².
        p_exact = 1000 + 1000 * math.sqrt(f / m.max_thrust_n)
        assert abs(p - p_exact) <= 0.5 + 1e-9
        lo, hi = thrust_of(max(p - 1, 1000)), thrust_of(min(p + 1, 2000))
        assert lo <= f + 1e-12 and f <= hi + 1e-12
    assert m.pwm_for_thrust(-1.0) == 1000
    assert m.pwm_for_thrust(1e3) == 2000
    assert thrust_of(2000) == pytest.approx(m.max_thrust_n)
