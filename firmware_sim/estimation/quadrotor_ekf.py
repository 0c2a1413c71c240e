"""Seed 002's 9-state EKF (§6.6): relative position and velocity in the vehicle-1 frame, attitude.

x = (p_x, p_y, p_z, ṗ_x, ṗ_y, ṗ_z, φ, θ, ψ): p = vehicle − target resolved in v1 (so −p_z is the
height above the target's ground), ṗ the vehicle's velocity resolved in v1, (φ, θ) roll and pitch,
ψ the relative heading ψ̃ = ψ_vehicle − ψ_t that the camera measures. Inputs: the rate gyros
(p, q, r) and the accelerometer's a_z = −F/m (§5.2) drive the prediction; the robot's speed V_t
and turn rate ψ̇_t are the feed-forward of §7.6 (zero when not communicated). Corrections:
altimeter (54), pixel location (55)–(56) as one 2-D update, vision heading (57).

f(x, u) is the seed's Table 4 model with two documented changes (docs/seed002_quadrotor.md):
- the v1 frame turns with the vehicle's heading rate ψ̇ = (q sφ + r cφ)/cθ, which adds
  ψ̇·(p_y, −p_x) to the position rows and ψ̇·(ṗ_y, −ṗ_x) to the velocity rows (exact kinematics
  in a rotating frame; without them a heading-locked vehicle circling with the robot integrates
  the centripetal acceleration into a velocity it does not have). `rotating_frame=False` drops
  them, giving the seed's model exactly;
- the target's motion enters as the seed's feed-forward f₁,₂ = ṗ − ṁ, with ṁ^{v1} =
  V_t (cos ψ̃, −sin ψ̃), and ψ̇̃ = ψ̇ − ψ̇_t; the seed also subtracts m̈ from the velocity rows, but
  those rows are the vehicle's own acceleration (35)–(37), so m̈ belongs in the controller's
  feed-forward (§7.6), not here.
A is its analytic Jacobian; [erratum] entry (9, 8) is +(q sφ + r cφ) sθ/c²θ (the seed prints it
with a minus sign; and prints A 9×10 and C₁, C₄ with 8 entries). The pixel model is the exact
projection, not the seed's small-angle form (which it matches to first order in φ, θ), and its
Jacobian is numerical, by the seed's forward difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sim.estimation.cd_ekf import ContinuousDiscreteEKF
from protocol.frames import body_to_down_camera, wrap_pi

PX, PY, PZ, VX, VY, VZ, PHI, THETA, PSI = range(9)
N_STATES = 9
HALF_PI = 0.5 * math.pi
_C_ALT = np.array([[0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])  # C₁ (58), 9 entries
_C_HEAD = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])  # C₄ (59)


@dataclass(frozen=True)
class QuadrotorEkfParams:
    """Sub-steps, noise densities and measurement noise of the 9-state EKF (SI)."""

    n_substeps: int = 5  # N per T_out
    imu_period_s: float = 0.005  # T_out: the IMU's sample period (the inputs are held over it)
    gyro_noise_rad_s: float = math.radians(0.2)  # σ per sample
    accel_noise_m_s2: float = 0.05  # σ per sample
    q_position: float = 1e-4  # model-error PSDs: m²/s, (m/s)²/s, rad²/s
    q_velocity: float = 1e-3
    q_attitude: float = 1e-6
    q_heading: float = 1e-6
    altimeter_noise_m: float = 0.02
    pixel_noise_px: float = 1.0
    heading_noise_rad: float = 0.02
    f_px: float = 554.256
    gravity_m_s2: float = 9.80665
    rotating_frame: bool = True
    jacobian_step: float = 1e-6  # Δ of the forward difference

    def __post_init__(self) -> None:
        if self.n_substeps < 1:
            raise ValueError("n_substeps must be ≥ 1")
        for name in ("imu_period_s", "f_px"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("gyro_noise_rad_s", "accel_noise_m_s2", "q_position", "q_velocity",
                     "q_attitude", "q_heading", "altimeter_noise_m", "pixel_noise_px",
                     "heading_noise_rad", "jacobian_step"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")


# -- the model ---------------------------------------------------------------------------------
def f(x: np.ndarray, gyro: tuple[float, float, float], a_z: float, V_t: float = 0.0,
      psi_dot_t: float = 0.0, g: float = 9.80665, rotating_frame: bool = True) -> np.ndarray:
    """ẋ = f(x, u) (Table 4 model, with the changes of the module docstring)."""
    px, py, _, vx, vy, vz, phi, theta, psi = x.tolist()
    p, q, r = gyro
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    qr = q * sf + r * cf
    psi_dot = qr / ct if rotating_frame else 0.0
    return np.array([
        vx - V_t * math.cos(psi) + psi_dot * py,
        vy + V_t * math.sin(psi) - psi_dot * px,
        vz,
        cf * st * a_z + psi_dot * vy,  # (35) with a_z = −F/m
        -sf * a_z - psi_dot * vx,  # (36)
        g + cf * ct * a_z,  # (37)
        p + qr * st / ct,  # (18)
        q * cf - r * sf,
        qr / ct - psi_dot_t,
    ])


def A_matrix(x: np.ndarray, gyro: tuple[float, float, float], a_z: float, V_t: float = 0.0,
             rotating_frame: bool = True) -> np.ndarray:
    """A = ∂f/∂x, analytic; entry (9, 8) (1-based) is the corrected +(q sφ + r cφ) sθ/c²θ."""
    px, py, _, vx, vy, _, phi, theta, psi = x.tolist()
    _, q, r = gyro
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    qr = q * sf + r * cf  # q sφ + r cφ
    dqr = q * cf - r * sf  # ∂(q sφ + r cφ)/∂φ
    c2 = ct * ct
    a79 = qr * st / c2  # ∂ψ̇/∂θ: (9, 8), corrected sign
    a76 = dqr / ct  # ∂ψ̇/∂φ
    if rotating_frame:
        w = qr / ct  # ψ̇ of the vehicle
        r1 = [0.0, w, 0.0, 1.0, 0.0, 0.0, py * a76, py * a79, V_t * math.sin(psi)]
        r2 = [-w, 0.0, 0.0, 0.0, 1.0, 0.0, -px * a76, -px * a79, V_t * math.cos(psi)]
        r4 = [0.0, 0.0, 0.0, 0.0, w, 0.0, -sf * st * a_z + vy * a76, cf * ct * a_z + vy * a79,
              0.0]
        r5 = [0.0, 0.0, 0.0, -w, 0.0, 0.0, -cf * a_z - vx * a76, -vx * a79, 0.0]
    else:
        r1 = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, V_t * math.sin(psi)]
        r2 = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, V_t * math.cos(psi)]
        r4 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -sf * st * a_z, cf * ct * a_z, 0.0]
        r5 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -cf * a_z, 0.0, 0.0]
    return np.array([
        r1, r2,
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        r4, r5,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -sf * ct * a_z, -cf * st * a_z, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dqr * st / ct, qr / c2, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -qr, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, a76, a79, 0.0],
    ])


def G_matrix(x: np.ndarray, rotating_frame: bool = True) -> np.ndarray:
    """G = ∂f/∂u for the noisy inputs u = (p, q, r, a_z): how sensor noise drives the state."""
    px, py, _, vx, vy, _, phi, theta, _ = x.tolist()
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    wq, wr = (sf / ct, cf / ct) if rotating_frame else (0.0, 0.0)  # ∂ψ̇/∂q, ∂ψ̇/∂r
    return np.array([
        [0.0, py * wq, py * wr, 0.0],
        [0.0, -px * wq, -px * wr, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, vy * wq, vy * wr, cf * st],
        [0.0, -vx * wq, -vx * wr, -sf],
        [0.0, 0.0, 0.0, cf * ct],
        [1.0, sf * st / ct, cf * st / ct, 0.0],
        [0.0, cf, -sf, 0.0],
        [0.0, sf / ct, cf / ct, 0.0],
    ])


# -- the measurements --------------------------------------------------------------------------
def c_altimeter(x: np.ndarray) -> np.ndarray:
    """c_alt(x) = −p_z (54)."""
    return np.array([-x[PZ]])


def c_pixels(x: np.ndarray, f_px: float) -> np.ndarray:
    """(ε_x, ε_y) (55)–(56): the target, d = −p, through R_{v1}^b and the camera's R_b^c.

    Works for complex x too (complex-step differentiation in the tests).
    """
    dx, dy, dz = -x[PX], -x[PY], -x[PZ]
    phi, theta = x[PHI], x[THETA]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    # d in the body: R_{v1}^b d, the transpose of the matrix of (20).
    b = (ct * dx - st * dz, sf * st * dx + cf * dy + sf * ct * dz,
         cf * st * dx - sf * dy + cf * ct * dz)
    X, Y, Z = body_to_down_camera(b)
    return np.array([f_px * X / Z, f_px * Y / Z])


def c_pixels_small_angle(x: np.ndarray, f_px: float) -> np.ndarray:
    """The seed's printed small-angle pixel model, for comparison (§6.6)."""
    px, py, pz, phi, theta = x[PX], x[PY], x[PZ], x[PHI], x[THETA]
    den = theta * px - phi * py + pz
    return np.array([f_px * (phi * theta * px + py + phi * pz) / den,
                     f_px * (-px + theta * pz) / den])


def c_heading(x: np.ndarray) -> np.ndarray:
    """c_ψ(x) = π/2 + ψ (57)."""
    return np.array([HALF_PI + x[PSI]])


def initial_state(height_m: float, eps_x_px: float, eps_y_px: float, heading_rad: float,
                  f_px: float) -> np.ndarray:
    """x̂₀ from a first altimeter reading and camera frame, taking the vehicle level and still
    (the seed starts Algorithm 2 from x̂ = 0, where the pixel model is singular: depth 0).

    Level, d = −p has depth −p_z = h, so ε_x = −f p_y/h and ε_y = f p_x/h; ψ̃ = y₄ − π/2.
    """
    if height_m <= 0 or f_px <= 0:
        raise ValueError("height_m and f_px must be > 0")
    return np.array([eps_y_px * height_m / f_px, -eps_x_px * height_m / f_px, -height_m,
                     0.0, 0.0, 0.0, 0.0, 0.0, wrap_pi(heading_rad - HALF_PI)])


def numerical_jacobian(c, x: np.ndarray, delta: float) -> np.ndarray:
    """∂c/∂x by the seed's forward difference (c(x + Δ e_i) − c(x)) / Δ."""
    c0 = np.asarray(c(x), dtype=float)
    J = np.empty((c0.size, x.size))
    for i in range(x.size):
        xi = x.copy()
        xi[i] += delta
        J[:, i] = (np.asarray(c(xi), dtype=float) - c0) / delta
    return J


def _wrap_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    return np.arctan2(np.sin(d), np.cos(d))


# -- the filter --------------------------------------------------------------------------------
class QuadrotorEKF:
    """Algorithm 2 on the 9-state model: `propagate` each T_out, `update_*` as sensors report."""

    def __init__(self, params: QuadrotorEkfParams, x0: np.ndarray, P0: np.ndarray) -> None:
        self.p = params
        self.filter = ContinuousDiscreteEKF(x0, P0, params.n_substeps)
        T = params.imu_period_s
        # Input noise as a PSD: a sample held over T has variance σ² → density σ² T.
        self._Qu = np.array([params.gyro_noise_rad_s ** 2 * T] * 3
                            + [params.accel_noise_m_s2 ** 2 * T])
        self._Qm = np.diag([params.q_position] * 3 + [params.q_velocity] * 3
                           + [params.q_attitude] * 2 + [params.q_heading])
        self._R_alt = np.array([[params.altimeter_noise_m ** 2]])
        self._R_pix = np.eye(2) * params.pixel_noise_px ** 2
        self._R_head = np.array([[params.heading_noise_rad ** 2]])

    @property
    def x(self) -> np.ndarray:
        return self.filter.x

    @property
    def P(self) -> np.ndarray:
        return self.filter.P

    def propagate(self, T_out: float, gyro: tuple[float, float, float], a_z: float,
                  V_t: float = 0.0, psi_dot_t: float = 0.0) -> None:
        """Prediction over T_out with the inputs held (and the robot's feed-forward)."""
        p = self.p
        g, rot, Qu, Qm = p.gravity_m_s2, p.rotating_frame, self._Qu, self._Qm

        def model(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            G = G_matrix(x, rot)
            return (f(x, gyro, a_z, V_t, psi_dot_t, g, rot), A_matrix(x, gyro, a_z, V_t, rot),
                    (G * Qu) @ G.T + Qm)

        self.filter.propagate(T_out, model)

    def update_altimeter(self, height_m: float) -> float:
        """Sensor 1 (54); returns the NIS."""
        x = self.filter.x
        return self.filter.update(np.array([height_m]), c_altimeter(x), _C_ALT, self._R_alt)

    def update_pixels(self, eps_x_px: float, eps_y_px: float) -> float:
        """Sensors 2–3 (55)–(56) as one 2-D update, numerical Jacobian; returns the NIS."""
        x = self.filter.x
        fp = self.p.f_px

        def c(xx: np.ndarray) -> np.ndarray:
            return c_pixels(xx, fp)

        C = numerical_jacobian(c, x, self.p.jacobian_step)
        return self.filter.update(np.array([eps_x_px, eps_y_px]), c(x), C, self._R_pix)

    def update_heading(self, heading_rad: float) -> float:
        """Sensor 4 (57), innovation wrapped to (−π, π]; returns the NIS."""
        x = self.filter.x
        nis = self.filter.update(np.array([heading_rad]), c_heading(x), _C_HEAD, self._R_head,
                                 residual=_wrap_residual)
        xx = self.filter.x
        xx[PSI] = wrap_pi(float(xx[PSI]))
        self.filter.x = xx
        return nis

    def nees(self, x_true: np.ndarray) -> float:
        """Normalised estimation error squared against a true state (ψ error wrapped)."""
        return self.filter.nees(x_true, angle_indices=(PSI,))
