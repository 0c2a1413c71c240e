"""Physical parameters of the eight-rotor aircraft (seed 000, section V).

The paper gives the model but no numbers. These defaults describe a plausible ~1 kg
octorotor of the paper's kind (carbon cross of 0.5 m span, four main and four lateral brushless
motors, a battery-and-avionics box under the centre); every value is configurable under
`[vehicle]` and `[rotors]`. The inertia is *computed* from the component geometry by eqs.
(39)–(43), as the paper does, not typed in.

Documented choices (see docs/architecture.md, "Model choices"):
- u_y sign: the paper writes u_y = f6 − f8 in (22) and u_y = f8 − f6 in (28). With body y toward
  the left rotor M4 (and M8), a left lateral rotor that pushes the aircraft left gives +y, so we
  take (28): u_y = f8 − f6.
- Drag: (25)/(44) write "+k_d ẋ"; with k_d ≥ 0 drag must oppose motion, so F_d = −K_d v.
- The battery box of (43) also carries the avionics (two MCUs, IMU, modem, cameras).
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_sim.kinds import KINDS

G = 9.80665
#: The vehicle compositions `[vehicle] kind` chooses from (`firmware_sim.kinds`).
VEHICLE_KINDS = tuple(KINDS)
#: The `session.position_source` values each kind flies with (its first is its own default
#: in the kind's config file): the octorotor's stereo vision or the ideal sensor; the
#: quadrotors' (seed 002's, seed 001's) downward camera, processed on board; the landing's
#: pad camera (seed 003), whose frames the ground station's pad vision processes.
KIND_POSITION_SOURCES = {"octorotor": ("stereo", "ideal"), "quadrotor": ("down_camera",),
                         "ozawa": ("down_camera",), "landing": ("pad_camera",)}


@dataclass(frozen=True)
class VehicleParams:
    """Which aircraft (`kind`: its composition of plant, sensors and computers,
    `firmware_sim.kinds`) and, for the octorotor, its component geometry, masses and
    aerodynamic coefficients (SI)."""

    kind: str = "octorotor"

    # Carbon-fibre cross: two slender rods of length l = 2·l_c (eq. 39).
    cross_mass_kg: float = 0.20
    cross_radius_m: float = 0.006
    arm_length_m: float = 0.25  # l_c, centre → main motor
    # Main motors as cylinders (eqs. 40–41).
    main_motor_mass_kg: float = 0.065
    main_motor_radius_m: float = 0.014
    main_motor_height_m: float = 0.028
    # Lateral motors (eq. 42).
    lateral_motor_mass_kg: float = 0.035
    lateral_motor_radius_m: float = 0.011
    lateral_motor_height_m: float = 0.020
    lateral_arm_m: float = 0.32  # l_a, centre → lateral motor
    lateral_height_m: float = 0.02  # lateral thrust line above the centre of mass
    # Battery + avionics box (eq. 43's battery term), centre l_0 below the body origin.
    battery_mass_kg: float = 0.38
    battery_length_m: float = 0.12  # b_a (along x)
    battery_width_m: float = 0.08  # b_w (along y)
    battery_height_m: float = 0.04  # b_h (along z)
    battery_offset_m: float = 0.04  # l_0
    # Aerodynamics.
    drag_n_per_m_s: tuple[float, float, float] = (0.10, 0.10, 0.15)  # K_d (25)
    friction_nm_per_rad_s: tuple[float, float, float] = (0.005, 0.005, 0.008)  # k_f
    extra_lift_slope: float = 0.64  # b: f9..f12 = b·(lateral thrust), Fig. 6a
    gravity_m_s2: float = G

    def __post_init__(self) -> None:
        if self.kind not in VEHICLE_KINDS:
            raise ValueError(f"kind must be one of {VEHICLE_KINDS}, not {self.kind!r}")
        for name, value in self.__dict__.items():
            values = value if isinstance(value, tuple) else (value,)
            if any(isinstance(v, float) and v < 0 for v in values):
                raise ValueError(f"{name} must be ≥ 0")
        for name in ("arm_length_m", "lateral_arm_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")

    @property
    def mass_kg(self) -> float:
        """Total mass m."""
        return (self.cross_mass_kg + 4 * self.main_motor_mass_kg
                + 4 * self.lateral_motor_mass_kg + self.battery_mass_kg)

    def inertia(self) -> tuple[float, float, float]:
        """Principal inertia (I_x, I_y, I_z) by eqs. (39)–(43), kg·m²."""
        mc, rc, lc = self.cross_mass_kg, self.cross_radius_m, self.arm_length_m
        l = 2 * lc
        # (39) two crossing slender rods.
        icx = icy = 0.75 * mc * rc**2 + mc * l**2 / 12
        icz = 0.5 * mc * rc**2 + mc * l**2 / 6
        # (40)–(41) main motors: M1, M3 on x; M2, M4 on y.
        mm, rm, hm = self.main_motor_mass_kg, self.main_motor_radius_m, self.main_motor_height_m
        own = 0.25 * mm * rm**2 + mm * hm**2 / 3
        i_main_x = 2 * own + 2 * (own + mm * lc**2)
        i_main_y = 2 * (own + mm * lc**2) + 2 * own
        i_main_z = 4 * (0.5 * mm * rm**2 + mm * lc**2)
        # (42) lateral motors: M5, M7 on x; M6, M8 on y.
        ma, ra, ha, la = (self.lateral_motor_mass_kg, self.lateral_motor_radius_m,
                          self.lateral_motor_height_m, self.lateral_arm_m)
        delta = 0.25 * ma * ra**2 + ma * ha**2 / 3 + ma * la**2
        axial = 0.5 * ma * ra**2
        i_lat_x = 2 * axial + 2 * delta  # m5x = m7x = axial; m6x = m8x = δ
        i_lat_y = 2 * delta + 2 * axial  # m5y = m7y = δ; m6y = m8y = axial
        i_lat_z = 4 * delta
        # (43) battery box.
        mb, ba, bw, bh, l0 = (self.battery_mass_kg, self.battery_length_m,
                              self.battery_width_m, self.battery_height_m,
                              self.battery_offset_m)
        ibx = mb * (bw**2 + bh**2) / 12 + mb * l0**2
        iby = mb * (ba**2 + bh**2) / 12 + mb * l0**2
        ibz = mb * (bw**2 + ba**2) / 12
        return (icx + i_main_x + i_lat_x + ibx,
                icy + i_main_y + i_lat_y + iby,
                icz + i_main_z + i_lat_z + ibz)


@dataclass(frozen=True)
class RotorParams:
    """Motor and propeller constants: f = k·ω², first-order lag, PWM 1000–2000 µs."""

    main_max_thrust_n: float = 5.0
    main_max_speed_rad_s: float = 1000.0
    main_time_constant_s: float = 0.05
    main_torque_ratio_m: float = 0.016  # k_r / k: reaction torque per newton of thrust
    lateral_max_thrust_n: float = 2.0
    lateral_max_speed_rad_s: float = 1200.0
    lateral_time_constant_s: float = 0.04
    lateral_torque_ratio_m: float = 0.010
    rotor_inertia_kg_m2: float = 2.5e-5  # main propeller + rotor, for the gyroscopic torque τ_g
    pwm_min_us: int = 1000
    pwm_max_us: int = 2000

    def __post_init__(self) -> None:
        for name in ("main_max_thrust_n", "main_max_speed_rad_s", "lateral_max_thrust_n",
                     "lateral_max_speed_rad_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("main_time_constant_s", "lateral_time_constant_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if not self.pwm_min_us < self.pwm_max_us:
            raise ValueError("pwm_min_us must be < pwm_max_us")
