"""Physical parameters of a "+" quadrotor (seeds 002 and 001), as plain data.

One plant module serves both quadrotor seeds; only these numbers differ:

- Seed 002 (Beard 2008) gives the model but no numbers. `hummingbird()` is the AscTec
  Hummingbird as RotorPy documents it (`rotorpy/vehicles/hummingbird_params.py`: mass 0.500 kg,
  arm 0.17 m, I = diag(3.65, 3.68, 7.03)·10⁻³ kg·m², k_η = 5.57·10⁻⁶ N/(rad/s)², k_m =
  1.36·10⁻⁷ N·m/(rad/s)², ω_max = 1500 rad/s, τ_m = 5 ms; its sources: a UNM thesis and IEEE
  paper 7991501). The inertia is *computed* from Beard's sphere-and-four-point-motors model
  (§2.3) with components chosen to reproduce it: a 0.268 kg sphere of radius 0.053 m and four
  0.058 kg motors give J = (3.654, 3.654, 7.006)·10⁻³ kg·m², within 0.8 % of the published
  values. The + layout replaces RotorPy's X layout (Beard's Fig. 12). Motors: F_i = k1 δ_i,
  τ_i = k2 δ_i with k1 = k_η ω_max² (12.53 N) and k2 = k_m ω_max² (0.306 N·m), so δ = 1 is
  the rotor at ω_max and hover is δ ≈ 0.098 (RotorPy's ω_max implies a thrust/weight of 10).
- Seed 001 (Ozawa & Chaumette) gives m = 0.90 kg, ℓ = 0.30 m, Î = diag(1.20, 1.20, 2.00)·10⁻³
  kg·m², κ = k2/k1 = 0.0158 m and the quadratic damping (66): `ozawa_chaumette(d1, d2)`.

Damping (seed 001): b1 = c1 v + d1 Q(v) v on the inertial velocity and b2 = c2 ω + d2 Q(ω) ω on
the body rates, Q(a) = diag(|a_i|). (66) prints only the quadratic terms; §2 says the friction is
"modeled as the first and the second powers of the velocity", hence c1, c2 (default 0; see
docs/seed001_ibvs.md for the values the seven cases use). Seed 002 neglects aerodynamics.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

G = 9.80665


def sphere_and_motors_inertia(sphere_mass_kg: float, sphere_radius_m: float,
                              motor_mass_kg: float, arm_m: float) -> tuple[float, float, float]:
    """(J_x, J_y, J_z) of a solid sphere plus four point motors at ℓ (seed 002, §2.3).

    J_x = J_y = 2MR²/5 + 2ℓ²m, J_z = 2MR²/5 + 4ℓ²m.
    """
    sphere = 0.4 * sphere_mass_kg * sphere_radius_m ** 2
    return (sphere + 2 * arm_m ** 2 * motor_mass_kg, sphere + 2 * arm_m ** 2 * motor_mass_kg,
            sphere + 4 * arm_m ** 2 * motor_mass_kg)


@dataclass(frozen=True)
class QuadrotorParams:
    """Mass, inertia, + geometry, motors and damping of a quadrotor (SI)."""

    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]  # (J_x, J_y, J_z), principal, body FRD
    arm_length_m: float  # ℓ, centre → each motor
    k1_n: float  # F_i = k1 δ_i: thrust of one motor at δ = 1
    k2_nm: float  # τ_i = k2 δ_i: reaction torque of one motor at δ = 1
    motor_time_constant_s: float = 0.005  # first-order lag of δ; 0 = none
    drag_d1: float = 0.0  # b1 = d1 Q(v) v (seed 001, (66)), N·s²/m²
    drag_d2: float = 0.0  # b2 = d2 Q(ω) ω, N·m·s²
    drag_c1: float = 0.0  # + c1 v: the first-power part of b1 (seed 001, §2), N·s/m
    drag_c2: float = 0.0  # + c2 ω: the first-power part of b2, N·m·s
    gravity_m_s2: float = G

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if any(v < 0 for v in values):
                raise ValueError(f"{f.name} must be ≥ 0")
        for name in ("mass_kg", "arm_length_m", "k1_n", "k2_nm"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if len(self.inertia_kg_m2) != 3 or min(self.inertia_kg_m2) <= 0:
            raise ValueError("inertia_kg_m2 must be three values > 0")

    @property
    def hover_delta(self) -> float:
        """The motor command δ at which the four motors carry the weight."""
        return self.mass_kg * self.gravity_m_s2 / (4 * self.k1_n)

    @property
    def torque_ratio_m(self) -> float:
        """κ = k2 / k1, reaction torque per newton of thrust."""
        return self.k2_nm / self.k1_n


# AscTec Hummingbird (RotorPy's hummingbird_params.py), inertia from §2.3's model.
_HB_OMEGA_MAX = 1500.0
_HB_K_ETA, _HB_K_M = 5.57e-6, 1.36e-7
_HB_ARM = 0.17
_HB_SPHERE_KG, _HB_SPHERE_R, _HB_MOTOR_KG = 0.268, 0.053, 0.058


def hummingbird(**overrides: float) -> QuadrotorParams:
    """Seed 002's airframe: the AscTec Hummingbird (see the module docstring)."""
    values: dict = dict(
        mass_kg=_HB_SPHERE_KG + 4 * _HB_MOTOR_KG,
        inertia_kg_m2=sphere_and_motors_inertia(_HB_SPHERE_KG, _HB_SPHERE_R, _HB_MOTOR_KG,
                                                _HB_ARM),
        arm_length_m=_HB_ARM,
        k1_n=_HB_K_ETA * _HB_OMEGA_MAX ** 2,
        k2_nm=_HB_K_M * _HB_OMEGA_MAX ** 2,
        motor_time_constant_s=0.005,
    )
    values.update(overrides)
    return QuadrotorParams(**values)


def ozawa_chaumette(d1: float = 100.0, d2: float = 0.5, k1_n: float = 9.0, c1: float = 0.0,
                    c2: float = 0.0, **overrides: float) -> QuadrotorParams:
    """Seed 001's airframe (section 5): m, ℓ, Î, κ and the damping (d1, d2) of its Table 2,
    with the optional first-power friction (c1, c2) of its §2.

    The seed gives no motor limit or lag: k1 (thrust per motor at δ = 1) defaults to 9 N, about
    four times the hover share of 2.2 N, and the lag to none (its control law outputs forces).
    """
    values: dict = dict(mass_kg=0.90, inertia_kg_m2=(1.20e-3, 1.20e-3, 2.00e-3),
                        arm_length_m=0.30, k1_n=k1_n, k2_nm=0.0158 * k1_n,
                        motor_time_constant_s=0.0, drag_d1=d1, drag_d2=d2,
                        drag_c1=c1, drag_c2=c2)
    values.update(overrides)
    return QuadrotorParams(**values)
