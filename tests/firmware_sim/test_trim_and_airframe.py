"""The trim (integral action) on its own, and the true airframe the plant flies apart from
the MCUs' nominal model ([plant])."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firmware_sim.config import ControlGains
from firmware_sim.control.trim import Trim
from firmware_sim.vehicle.airframe import PlantParams, TrueAirframe, draw_airframe
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import wrench_matrix


def test_trim_removes_a_constant_disturbance_that_the_pd_law_cannot():
    """ẍ = −b1 ẋ − b2 x + d: the PD law settles at d/b2; with the trim at 0 (the loop
    s³ + b1 s² + b2 s + b2/T_i, stable for T_i > 1/b1)."""
    b1, b2, d, dt = 2.3, 1.2, 0.3, 0.01
    finals = []
    for ti in (0.0, 2.0):
        tr = Trim(ti, limit=1.0)
        x = v = 0.0
        for _ in range(int(40 / dt)):
            a = -b1 * v - b2 * x + tr.value(b2) + d
            tr.update(x, dt, b2, saturated=False)
            v += a * dt
            x += v * dt
        finals.append(x)
    assert finals[0] == pytest.approx(d / b2, rel=1e-3)
    assert abs(finals[1]) < 1e-3


def test_trim_holds_at_its_limit_and_waits_out_saturation_and_fast_transients():
    tr = Trim(1.0, limit=0.5)
    for _ in range(1000):
        tr.update(1.0, 0.01, 2.0, saturated=False)  # pushes c negative
    assert tr.value(2.0) == -0.5  # clamped, and the integral stops growing there
    frozen = tr.integral
    tr.update(1.0, 0.01, 2.0, saturated=False)
    assert tr.integral == frozen
    tr.update(-1.0, 0.01, 2.0, saturated=True)
    assert tr.integral == frozen  # no integration while the loop is saturated
    g = Trim(1.0, 1.0, rate_gate=0.02)
    g.update(0.5, 0.1, 1.0, saturated=False, rate=0.05)  # approaching the setpoint
    assert g.integral == 0.0
    g.update(0.5, 0.1, 1.0, saturated=False, rate=0.01)  # near steady state
    assert g.integral == pytest.approx(0.05)
    assert Trim(0.0, 1.0).value(5.0) == 0.0  # T_i = 0: no trim at all


def test_readings_of_table_one():
    g = ControlGains()
    a, sigma = g.attitude_law()
    # Pitch/roll in the 0.1 s time unit, yaw as printed, σ's as printed (SI).
    assert a == pytest.approx((3.2, 1.5, 20.0, 30.0, 20.0, 30.0)) and sigma == 150.0
    assert g.integral_times() == (1.0, 2.0) and g.position_saturation() == 250.0
    lit = dataclasses.replace(g, reading="si_literal")
    assert lit.attitude_law() == ((3.2, 1.5, 2.0, 0.3, 2.0, 0.3), 150.0)
    assert lit.integral_times() == (0.0, 0.0)
    with pytest.raises(ValueError, match="reading"):
        ControlGains(reading="cgs")


def test_nominal_airframe_is_the_model_exactly():
    v, r = VehicleParams(), RotorParams()
    af = draw_airframe(v, r, PlantParams(tolerance=0.0, com_tolerance_m=0.0),
                       np.random.default_rng(1))
    nominal = TrueAirframe.nominal(v, r)
    assert af.mass_kg == pytest.approx(v.mass_kg) and af.inertia == pytest.approx(v.inertia())
    assert af.thrust_scale == nominal.thrust_scale and af.com_offset_m == (0.0, 0.0, 0.0)
    a = Aircraft(v, r, 1000, af)
    np.testing.assert_array_equal(a.W, wrench_matrix(v, r))


def test_draws_stay_within_tolerance_and_repeat_per_seed():
    v, r = VehicleParams(), RotorParams()
    p = PlantParams(tolerance=0.05, com_tolerance_m=0.002)
    afs = [draw_airframe(v, r, p, np.random.default_rng(s)) for s in range(50)]
    for af in afs:
        d = af.deviations(v)
        rel = [d["mass_rel"], d["extra_lift_slope_rel"], *d["inertia_rel"], *d["thrust_rel"],
               *d["torque_ratio_rel"], *d["lag_rel"], *d["drag_rel"]]
        assert max(abs(x) for x in rel) <= 0.05 + 1e-12
        assert max(abs(c) for c in d["com_offset_m"]) <= 0.002 + 1e-12
    assert len({af.mass_kg for af in afs}) == 50  # every seed its own airframe
    again = draw_airframe(v, r, p, np.random.default_rng(7))
    assert again == afs[7]


def test_centre_of_mass_offset_makes_the_hover_thrust_pitch_the_aircraft():
    """CoM 5 mm forward: the main thrust (≈ m g) has a lever of 5 mm about the true centre,
    τ_y = +m g·0.005 — by W's moments about the shifted centre (r × F, z up)."""
    v, r = VehicleParams(), RotorParams()
    af = dataclasses.replace(TrueAirframe.nominal(v, r), com_offset_m=(0.005, 0.0, 0.0))
    W = Aircraft(v, r, 1000, af).W
    f_hover = np.array([1.0, 1.0, 1.0, 1.0, 0, 0, 0, 0]) * v.mass_kg * v.gravity_m_s2 / 4
    tau = W[3:] @ f_hover
    assert tau[1] == pytest.approx(v.mass_kg * v.gravity_m_s2 * 0.005, rel=1e-9)
    assert abs(tau[0]) < 1e-12


def test_plant_params_name_bad_values():
    with pytest.raises(ValueError, match="tolerance"):
        PlantParams(tolerance=0.6)
    with pytest.raises(ValueError, match="mass_scale"):
        PlantParams(mass_scale=0.0)
    with pytest.raises(ValueError, match="com_offset_m"):
        PlantParams(com_offset_m=(0.2, 0.0, 0.0))
