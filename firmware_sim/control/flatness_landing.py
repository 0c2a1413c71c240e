"""Seed 003 chapter 5: the differential-flatness landing controller, as pure functions.

Frames (the seed's): inertial z **down** (gravity +g e3, the pad at z = 0, MAVLink's NED
orientation), body z down along the camera's optical axis, thrust −T_M along body z.
Θ = (φ, θ, ψ) are Z–Y–X Euler angles, R = exp(ê3ψ) exp(ê2θ) exp(ê1φ) (§5). SI units.

The outer system (5.5) with the coupling h neglected — exact for a multirotor, where there is
no rotor flapping or tail rotor (docs/seed003_landing.md) — is
    p̈ = g e3 − (T_M/m) R(Θ) e3,
differentially flat with flat outputs (p, ψ). The controller:

* pseudo-input (5.6): v_p = p̈_d + K_v(ṗ − ṗ_d) + K_p(p − p_d), K = k·I with
  s² − k_v s − k_p = (s − λ1)(s − λ2) for the outer poles λ = (−2, −0.45) (§6.2);
* flatness inversion Φ (5.7): (Θ_d, T_Md) = Φ(v_p, ψ_d) — T_M = m‖v_p − g e3‖,
  φ = asin((−v_x sψ + v_y cψ)/(T_M/m)), θ = atan2((v_x cψ + v_y sψ)/(−T_M cφ/m),
  (v_z − g)/(−T_M cφ/m));
* inner attitude loop: Θ⁽³⁾ = V_Θ (feedback linearisation, §6.2), three decoupled
  pole-placement loops with poles −10, −7 ± 7.1414i: e⁽³⁾ + c2 ë + c1 ė + c0 e = 0 for
  e = Θ − Θ_d;
* thrust: Ṫ_M = Ṫ_Md + λ_T (T_M − T_Md), λ_T = −5 (dynamic inversion, §6.2).

With `feedforward=True` the inner loops track Θ_d(t), T_Md(t) with their derivatives, computed
exactly by propagating Taylor jets of v_p through Φ (`taylor_jet`); the closed loop in error
coordinates is then block triangular (inner error autonomous, outer error driven by it — the
structure of Theorem 5.1), and its linearisation has exactly the designed poles. With
`feedforward=False` the inner loops regulate to Θ_d, T_Md as if constant — the simplification
the seed's §5.4 analyses (Theorem 5.2); the poles then move (docs/seed003_landing.md gives the
characteristic polynomials).

The descent reference is a pair of degree-9 polynomial segments (continuous to the 4th
derivative): from the start to a hover point above the pad, then down to touchdown on the pad
with a chosen sink rate, after which the reference keeps sinking at that rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from firmware_sim.control.taylor_jet import Jet, asin, atan2, sin_cos, sqrt

G = 9.80665

#: The seed's poles (§6.2).
OUTER_POLES = (-2.0, -0.45)
ATTITUDE_POLES = (-10.0, complex(-7.0, 7.1414), complex(-7.0, -7.1414))
THRUST_POLE = -5.0


@dataclass(frozen=True)
class FlatnessGains:
    """Pole placement of the outer loop (5.6), the attitude loops and the thrust loop."""

    outer_poles: tuple[float, float] = OUTER_POLES
    attitude_poles: tuple[complex, complex, complex] = ATTITUDE_POLES
    thrust_pole: float = THRUST_POLE

    def __post_init__(self) -> None:
        if len(self.outer_poles) != 2 or len(self.attitude_poles) != 3:
            raise ValueError("outer_poles needs 2 poles and attitude_poles 3")
        for name, poles in (("outer_poles", self.outer_poles),
                            ("attitude_poles", self.attitude_poles),
                            ("thrust_pole", (self.thrust_pole,))):
            if any(complex(p).real >= 0 for p in poles):
                raise ValueError(f"{name} must all have negative real parts, got {poles}")
        c = np.poly(self.attitude_poles)
        if np.abs(c.imag).max() > 1e-9:
            raise ValueError("attitude_poles must be real or come in conjugate pairs")

    @property
    def k_v(self) -> float:
        """K_v = k_v I in (5.6): the sum of the outer poles."""
        return float(sum(self.outer_poles))

    @property
    def k_p(self) -> float:
        """K_p = k_p I in (5.6): minus the product of the outer poles."""
        return float(-self.outer_poles[0] * self.outer_poles[1])

    @cached_property
    def attitude_coeffs(self) -> tuple[float, float, float]:
        """(c0, c1, c2) of s³ + c2 s² + c1 s + c0 = Π(s − λᵢ)."""
        c = np.poly(self.attitude_poles).real
        return float(c[3]), float(c[2]), float(c[1])


DEFAULT_GAINS = FlatnessGains()


@dataclass(frozen=True)
class FlatReference:
    """A flat-output reference at one instant: p_d and its derivatives 0..5 (rows, m·s⁻ᵏ), ψ_d
    and its derivatives 0..3."""

    p: np.ndarray  # (6, 3)
    psi: np.ndarray  # (4,)


@dataclass(frozen=True)
class InnerOuterState:
    """The state the seed's controller feeds back (§6.1: vision gives p, ṗ, Θ, Θ̇).

    Θ̈ and T_M complete the inner system's state (Θ⁽³⁾ = V_Θ and Ṫ_M are the inputs).
    """

    p: np.ndarray
    p_dot: np.ndarray
    theta: np.ndarray  # (φ, θ, ψ)
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    thrust: float


@dataclass(frozen=True)
class LandingCommand:
    """The controller's output: the inner system's inputs and the desired inner outputs."""

    theta_jerk: np.ndarray  # V_Θ = Θ⁽³⁾ command (rad/s³)
    thrust_rate: float  # Ṫ_M command (N/s)
    theta_d: np.ndarray  # Θ_d (rad)
    thrust_d: float  # T_Md (N)
    v_p: np.ndarray  # the pseudo-input (5.6), m/s²
    #: with the feed-forward: Θ̇_d, Θ̈_d (rad/s, rad/s²) and Ṫ_Md (N/s), for a vehicle's own
    #: attitude loop (a multirotor's inner system differs from the seed's Θ⁽³⁾ = V_Θ)
    theta_d_dot: np.ndarray | None = None
    theta_d_ddot: np.ndarray | None = None
    thrust_d_rate: float | None = None


def wrap_pi(a: float) -> float:
    """Angle in (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


def pseudo_input(p: np.ndarray, p_dot: np.ndarray, ref: FlatReference,
                 gains: FlatnessGains) -> np.ndarray:
    """v_p = p̈_d + K_v(ṗ − ṗ_d) + K_p(p − p_d), eq. (5.6)."""
    return ref.p[2] + gains.k_v * (np.asarray(p_dot) - ref.p[1]) + gains.k_p * (
        np.asarray(p) - ref.p[0])


def _phi_jets(vp: list[Jet], psi: Jet, mass: float, g: float) -> tuple[list[Jet], Jet]:
    """Φ of §5.3 on jets: ([φ, θ, ψ], T_M)."""
    vx, vy, vz = vp
    tm = sqrt(vx * vx + vy * vy + (vz - g) * (vz - g))  # T_M/m
    s_psi, c_psi = sin_cos(psi)
    phi = asin((-1.0 * vx * s_psi + vy * c_psi) / tm)
    _, c_phi = sin_cos(phi)
    k = -1.0 * tm * c_phi
    theta = atan2((vx * c_psi + vy * s_psi) / k, (vz - g) / k)
    return [phi, theta, psi], tm * mass


def flat_inversion(p_ddot: np.ndarray, psi: float, mass: float,
                   g: float = G) -> tuple[np.ndarray, float]:
    """(Θ, T_M) = Φ(p̈, ψ) (§5.3): the attitude and thrust that produce p̈ with heading ψ.

    Raises ValueError when p̈ = g e3 (free fall: no thrust direction) or φ, θ reach ±π/2.
    """
    a = np.asarray(p_ddot, dtype=float).reshape(3)
    if np.linalg.norm(a - [0.0, 0.0, g]) < 1e-9:
        raise ValueError("p̈ = g e3 (free fall): the thrust direction is undefined")
    ang, T = _phi_jets([Jet([a[0]]), Jet([a[1]]), Jet([a[2]])], Jet([psi]), mass, g)
    out = np.array([j.c[0] for j in ang])
    if abs(out[0]) >= math.pi / 2 - 1e-9 or abs(out[1]) >= math.pi / 2 - 1e-9:
        raise ValueError("Φ is singular: φ or θ at ±π/2 (§5.3)")
    return out, float(T.c[0])


def _accel_jets(theta: list[Jet], thrust: Jet, mass: float, g: float) -> list[Jet]:
    """p̈ = g e3 − (T_M/m) R(Θ) e3 (5.5, h = 0) on jets."""
    s_phi, c_phi = sin_cos(theta[0])
    s_th, c_th = sin_cos(theta[1])
    s_psi, c_psi = sin_cos(theta[2])
    tm = thrust / mass
    r13 = c_psi * s_th * c_phi + s_psi * s_phi
    r23 = s_psi * s_th * c_phi - c_psi * s_phi
    r33 = c_th * c_phi
    return [-1.0 * tm * r13, -1.0 * tm * r23, g - tm * r33]


def outer_acceleration(theta: np.ndarray, thrust: float, mass: float,
                       g: float = G) -> np.ndarray:
    """p̈ of the outer system (5.5) with h = 0, for attitude Θ and thrust T_M."""
    a = _accel_jets([Jet([float(t)]) for t in theta], Jet([float(thrust)]), mass, g)
    return np.array([j.c[0] for j in a])


def landing_control(state: InnerOuterState, ref: FlatReference, mass: float,
                    gains: FlatnessGains | None = None, feedforward: bool = True,
                    g: float = G) -> LandingCommand:
    """The seed's controller (Fig. 5.3): V_Θ and Ṫ_M from the state and the flat reference."""
    gains = gains or DEFAULT_GAINS
    c0, c1, c2 = gains.attitude_coeffs
    lam_t = gains.thrust_pole
    kv, kp = gains.k_v, gains.k_p
    P = np.asarray(ref.p, dtype=float)
    psi_d = np.asarray(ref.psi, dtype=float)
    th = np.asarray(state.theta, dtype=float)
    thd = np.asarray(state.theta_dot, dtype=float)
    thdd = np.asarray(state.theta_ddot, dtype=float)
    T = float(state.thrust)
    e0 = np.asarray(state.p, dtype=float) - P[0]
    e1 = np.asarray(state.p_dot, dtype=float) - P[1]
    vp0 = P[2] + kv * e1 + kp * e0  # (5.6)

    if not feedforward:
        theta_d, T_d = flat_inversion(vp0, float(psi_d[0]), mass, g)
        e = th - theta_d
        e[2] = wrap_pi(e[2])
        V = -c2 * thdd - c1 * thd - c0 * e
        return LandingCommand(theta_jerk=V, thrust_rate=lam_t * (T - T_d), theta_d=theta_d,
                              thrust_d=T_d, v_p=vp0)

    def vp_jets(vp_derivs: list[np.ndarray]) -> list[Jet]:
        return [Jet.from_derivatives([d[i] for d in vp_derivs]) for i in range(3)]

    def thrust_d(vp_derivs: list[np.ndarray]) -> list[float]:
        """T_Md and its derivatives: the first line of Φ, T_M = m‖v_p − g e3‖."""
        vx, vy, vz = vp_jets(vp_derivs)
        return (sqrt(vx * vx + vy * vy + (vz - g) * (vz - g)) * mass).derivatives()

    # Order by order: each derivative of v_p needs one more derivative of p̈, which needs one
    # more of (Θ, T_M); those of T_M follow from the thrust law itself.
    a0 = outer_acceleration(th, T, mass, g)
    vp1 = P[3] + kv * (a0 - P[2]) + kp * e1
    Td = thrust_d([vp0, vp1])
    T1 = Td[1] + lam_t * (T - Td[0])
    a_j = _accel_jets([Jet.from_derivatives([th[i], thd[i]]) for i in range(3)],
                      Jet.from_derivatives([T, T1]), mass, g)
    a1 = np.array([j.derivatives()[1] for j in a_j])
    vp2 = P[4] + kv * (a1 - P[3]) + kp * (a0 - P[2])
    Td = thrust_d([vp0, vp1, vp2])
    T2 = Td[2] + lam_t * (T1 - Td[1])
    a_j = _accel_jets([Jet.from_derivatives([th[i], thd[i], thdd[i]]) for i in range(3)],
                      Jet.from_derivatives([T, T1, T2]), mass, g)
    a2 = np.array([j.derivatives()[2] for j in a_j])
    vp3 = P[5] + kv * (a2 - P[4]) + kp * (a1 - P[3])
    ang, Tj = _phi_jets(vp_jets([vp0, vp1, vp2, vp3]), Jet.from_derivatives(psi_d), mass, g)
    D = np.array([j.derivatives() for j in ang])  # (3, 4): Θ_d and its derivatives
    e = th - D[:, 0]
    e[2] = wrap_pi(e[2])
    V = D[:, 3] - c2 * (thdd - D[:, 2]) - c1 * (thd - D[:, 1]) - c0 * e
    return LandingCommand(theta_jerk=V, thrust_rate=float(T1), theta_d=D[:, 0],
                          thrust_d=float(Tj.c[0]), v_p=vp0, theta_d_dot=D[:, 1],
                          theta_d_ddot=D[:, 2], thrust_d_rate=float(Td[1]))


# --- the descent reference ----------------------------------------------------------------

def _segment(t0: float, t1: float, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Degree-9 polynomial coefficients (highest first, in τ = t − t0) meeting the given
    derivatives 0..4 at t0 (start) and t1 (end)."""
    T = t1 - t0
    M = np.zeros((10, 10))
    b = np.zeros(10)
    for k in range(5):
        for j in range(k, 10):  # d^k/dτ^k τ^j = j!/(j−k)! τ^(j−k)
            f = math.factorial(j) / math.factorial(j - k)
            if j == k:
                M[k, j] = f
            M[5 + k, j] = f * T ** (j - k)
        b[k], b[5 + k] = start[k], end[k]
    return np.linalg.solve(M, b)[::-1]


def _derivative_polys(coef: np.ndarray, n: int) -> list[np.ndarray]:
    """The polynomial coef (highest first) and its first n − 1 derivatives."""
    out = [np.asarray(coef, dtype=float)]
    for _ in range(n - 1):
        out.append(np.polyder(out[-1]))
    return out


def _eval(polys: list[np.ndarray], tau: float) -> np.ndarray:
    return np.array([np.polyval(c, tau) for c in polys])


@dataclass(frozen=True)
class DescentPlan:
    """A smooth approach-and-descent to touchdown (NED-like frame, z down, metres, seconds).

    start → hover point (pad + hover_height above it, heading psi_pad) in t_approach, hold for
    t_hold, then down to the pad surface in t_descent, arriving with vertical speed
    touchdown_speed (m/s, > 0 = downwards) and zero acceleration; afterwards the reference keeps
    sinking at that speed (the vehicle side stops it on contact).
    """

    start: tuple[float, float, float]
    pad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    psi_start: float = 0.0
    psi_pad: float = 0.0
    hover_height: float = 1.0
    t_approach: float = 10.0
    t_hold: float = 2.0
    t_descent: float = 6.0
    touchdown_speed: float = 0.2

    def __post_init__(self) -> None:
        for name in ("t_approach", "t_descent", "hover_height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.t_hold < 0 or self.touchdown_speed < 0:
            raise ValueError("t_hold and touchdown_speed must be ≥ 0")

    @property
    def touchdown_time(self) -> float:
        return self.t_approach + self.t_hold + self.t_descent


@lru_cache(maxsize=32)
def _plan_polys(plan: DescentPlan) -> dict:
    """The plan's polynomial segments with their derivatives, computed once per plan."""
    z5 = np.zeros(5)
    pad = np.asarray(plan.pad, dtype=float)
    hover = pad - np.array([0.0, 0.0, plan.hover_height])
    start = np.asarray(plan.start, dtype=float)

    def seg(t0, t1, a0, a1, v1=0.0, n=6):
        s, e = z5.copy(), z5.copy()
        s[0], e[0], e[1] = a0, a1, v1
        return _derivative_polys(_segment(t0, t1, s, e), n)

    return {
        "hover": hover,
        "approach": [seg(0.0, plan.t_approach, start[i], hover[i]) for i in range(3)],
        "yaw": seg(0.0, plan.t_approach, plan.psi_start, plan.psi_pad, n=4),
        "descent": seg(0.0, plan.t_descent, hover[2], pad[2], plan.touchdown_speed),
    }


def descent_reference(plan: DescentPlan, t: float) -> FlatReference:
    """The flat reference (p_d, ψ_d with derivatives) of `plan` at time t (s)."""
    polys = _plan_polys(plan)
    hover = polys["hover"]
    t1 = plan.t_approach
    t2 = t1 + plan.t_hold
    t3 = plan.touchdown_time
    P = np.zeros((6, 3))
    psi = np.zeros(4)
    if t <= 0.0:
        P[0] = plan.start
        psi[0] = plan.psi_start
    elif t < t1:
        for i in range(3):
            P[:, i] = _eval(polys["approach"][i], t)
        psi[:] = _eval(polys["yaw"], t)
    else:
        psi[0] = plan.psi_pad
        P[0, :2] = hover[:2]
        if t < t2:
            P[0, 2] = hover[2]
        elif t < t3:
            P[:, 2] = _eval(polys["descent"], t - t2)
        else:
            P[0, 2] = plan.pad[2] + plan.touchdown_speed * (t - t3)
            P[1, 2] = plan.touchdown_speed
    return FlatReference(p=P, psi=psi)
