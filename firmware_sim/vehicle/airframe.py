"""The *true* airframe the plant flies, apart from the nominal model the MCUs assume.

No real aircraft is known to a few percent: masses are weighed, inertias estimated, rotor
constants measured on a bench for one motor of a batch, the extra-lift slope read off a curve
(Fig. 6a), the centre of mass balanced by hand. The MCUs are built on the nominal numbers
(`[vehicle]`, `[rotors]`); the plant integrates a `TrueAirframe` drawn from them by `[plant]`:

- fixed offsets — `*_scale` factors (1 = nominal) and `com_offset_m` — for a deliberate
  mismatch ("what if the thrust constant is 5 % low?");
- seeded draws — every relative parameter × (1 + U(−tolerance, +tolerance)), each rotor's
  thrust constant, reaction-torque ratio and time constant on its own (motor-to-motor
  spread), the centre of mass within ±`com_tolerance_m` on each axis — from the session's
  random stream "plant", so a seed always gives the same airframe (lockstep repeats it bit
  for bit).

The parameters drawn: mass, inertia (each axis), main and lateral rotor thrust constants
(per rotor), reaction-torque ratios (per rotor), motor time constants (per rotor), the
extra-lift slope b, the translational drag K_d (each axis) and the centre-of-mass offset.
Everything else (geometry of the cross, gravity, PWM range) is as nominal.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import MAIN, N_ROTORS

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PlantParams:
    """`[plant]`: how the true airframe differs from the nominal model (module notes).

    tolerance: half-width of the uniform relative draw on every relative parameter (0: none).
    com_tolerance_m: half-width of the uniform draw of the centre of mass on each axis.
    *_scale: fixed factors on top of the draws; com_offset_m: a fixed offset of the centre
    of mass from the body origin the MCUs assume (body axes, m).
    """

    tolerance: float = 0.02
    com_tolerance_m: float = 0.002
    mass_scale: float = 1.0
    inertia_scale: Vec3 = (1.0, 1.0, 1.0)
    thrust_scale: float = 1.0
    torque_ratio_scale: float = 1.0
    motor_lag_scale: float = 1.0
    extra_lift_slope_scale: float = 1.0
    drag_scale: float = 1.0
    com_offset_m: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not 0.0 <= self.tolerance < 0.5:
            raise ValueError("tolerance must be in [0, 0.5)")
        if not 0.0 <= self.com_tolerance_m <= 0.1:
            raise ValueError("com_tolerance_m must be in [0, 0.1] m")
        for name in ("mass_scale", "thrust_scale", "torque_ratio_scale", "motor_lag_scale",
                     "extra_lift_slope_scale", "drag_scale"):
            if not 0.0 < getattr(self, name) < 10.0:
                raise ValueError(f"{name} must be in (0, 10)")
        if not all(0.0 < v < 10.0 for v in self.inertia_scale):
            raise ValueError("inertia_scale must be in (0, 10) on every axis")
        if not all(abs(v) <= 0.1 for v in self.com_offset_m):
            raise ValueError("com_offset_m must be within ±0.1 m on every axis")


@dataclass(frozen=True)
class TrueAirframe:
    """The numbers the plant integrates (SI); `nominal` gives the MCUs' model exactly."""

    vehicle: VehicleParams  # with the true extra-lift slope and drag
    rotors: RotorParams
    mass_kg: float
    inertia: Vec3
    thrust_scale: tuple[float, ...]  # per rotor, × nominal k (thrust at a given PWM)
    torque_ratio_scale: tuple[float, ...]  # per rotor, × nominal k_r/k
    lag_scale: tuple[float, ...]  # per rotor, × nominal time constant
    com_offset_m: Vec3

    @classmethod
    def nominal(cls, vehicle: VehicleParams, rotors: RotorParams) -> TrueAirframe:
        ones = (1.0,) * N_ROTORS
        return cls(vehicle, rotors, vehicle.mass_kg, vehicle.inertia(), ones, ones, ones,
                   (0.0, 0.0, 0.0))

    def time_constants(self) -> list[float]:
        r = self.rotors
        return [(r.main_time_constant_s if i in MAIN else r.lateral_time_constant_s)
                * self.lag_scale[i] for i in range(N_ROTORS)]

    def deviations(self, vehicle: VehicleParams) -> dict[str, object]:
        """How far this airframe is from the nominal `vehicle` (summary.json `plant`)."""
        J0 = vehicle.inertia()
        return {
            "mass_rel": self.mass_kg / vehicle.mass_kg - 1.0,
            "inertia_rel": [j / j0 - 1.0 for j, j0 in zip(self.inertia, J0, strict=True)],
            "thrust_rel": [s - 1.0 for s in self.thrust_scale],
            "torque_ratio_rel": [s - 1.0 for s in self.torque_ratio_scale],
            "lag_rel": [s - 1.0 for s in self.lag_scale],
            "extra_lift_slope_rel": self.vehicle.extra_lift_slope / vehicle.extra_lift_slope
            - 1.0,
            "drag_rel": [d / d0 - 1.0 if d0 else 0.0 for d, d0 in
                         zip(self.vehicle.drag_n_per_m_s, vehicle.drag_n_per_m_s, strict=True)],
            "com_offset_m": list(self.com_offset_m),
        }


def draw_airframe(vehicle: VehicleParams, rotors: RotorParams, p: PlantParams,
                  rng: np.random.Generator) -> TrueAirframe:
    """The true airframe: nominal × fixed scales × seeded draws (module notes).

    The draws are taken in a fixed order whatever the tolerance (so changing one tolerance
    does not reshuffle the others' draws), 1 + t·u with u ~ U(−1, 1).
    """
    u = rng.uniform(-1.0, 1.0, 3 * N_ROTORS + 11)  # mass, J (3), b, drag (3), com (3)
    t = p.tolerance
    it = iter(u.tolist())

    def rel() -> float:
        return 1.0 + t * next(it)

    mass = vehicle.mass_kg * p.mass_scale * rel()
    inertia = tuple(j * s * rel() for j, s in zip(vehicle.inertia(), p.inertia_scale,
                                                    strict=True))
    thrust = tuple(p.thrust_scale * rel() for _ in range(N_ROTORS))
    torque = tuple(p.torque_ratio_scale * rel() for _ in range(N_ROTORS))
    lag = tuple(p.motor_lag_scale * rel() for _ in range(N_ROTORS))
    b = vehicle.extra_lift_slope * p.extra_lift_slope_scale * rel()
    drag = tuple(d * p.drag_scale * rel() for d in vehicle.drag_n_per_m_s)
    com = tuple(c + p.com_tolerance_m * next(it) for c in p.com_offset_m)
    true_vehicle = dataclasses.replace(vehicle, extra_lift_slope=b,
                                       drag_n_per_m_s=drag)  # type: ignore[arg-type]
    return TrueAirframe(true_vehicle, rotors, mass, inertia, thrust, torque,  # type: ignore[arg-type]
                        lag, com)  # type: ignore[arg-type]
