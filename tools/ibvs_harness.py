"""A closed-loop harness for seed 001 without a session: the quadrotor, its IMU, the downward
camera over four landmarks and the image-moment law (56) with the virtual spring, in one loop.

Ozawa & Chaumette's simulation (§6) as a plain Python loop in integer microseconds, on the
shared plant (`firmware_sim.vehicle.quadrotor` with `ozawa_chaumette()`): every control period
(1 ms) the plant has stepped, the IMU gives ʳy and ʳω (true, or through `imu.py`'s noise model
and the complementary filter of `gravity_direction.py`), and the on-board
`SpringIbvsController` forms (τ1, τ2) from the image terms of the last frame; every vision
period (33 ms, or 10 ms in case 4) the landmarks are projected through the camera (optionally
with Gaussian pixel noise) and a new frame replaces the held one. The desired view s* is the
noise-free image at the goal pose. The wrench reaches the body through the mixer, exactly by
default (the paper's law outputs forces; `actuators = "motors"` applies the [0, 1] limits).

Frames: the plant is NED / body FRD (seed 002); the law and the cases use the paper's z-up
world and body (x forward, y left, z up), `protocol.frames`' paper frame — positions map by
diag(1, −1, −1), yaw ψ_paper = −ψ_NED. Everything seeded: a run repeats bit for bit.
`run_case(load_case("configs/ozawa/case1.toml"))` flies one of the seven cases of Table 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from firmware_sim.control.ibvs_controller import IbvsLawOptions, SpringIbvsController
from firmware_sim.control.ibvs_spring import SpringIbvsGains, desired_view, gravity_direction
from firmware_sim.estimation.gravity_direction import GravityDirectionFilter
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.landmarks import (
    DEFAULT_LANDMARKS_W,
    DownwardCameraSpec,
    noisy_landmark_points,
    normalised_points,
    project_landmarks,
)
from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_params import ozawa_chaumette
from firmware_sim.vehicle.quadrotor_sensors import quadrotor_imu_params
from protocol.config import build, load_toml
from protocol.frames import euler_zyx_to_R, ned_to_paper, paper_to_ned, zup_rotation_to_ned

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Pose:
    """A level pose in the paper's world frame (z up): position (m) and yaw θ3 (rad)."""

    position_m: Vec3 = (0.0, 0.0, 0.5)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if len(self.position_m) != 3 or not self.position_m[2] > 0:
            raise ValueError("position_m must be (x, y, z) with z > 0 (above the landmarks)")


@dataclass(frozen=True)
class PlantSpec:
    """The friction of seed 001: quadratic (66), Table 2's (d1, d2), and the first-power part of
    §2, (c1, c2) (remedy (a)); `actuators`: "ideal" (the wrench exactly) or "motors"."""

    d1: float = 100.0  # kg/m
    d2: float = 0.5  # kg·m²/rad²
    c1: float = 0.0  # N·s/m
    c2: float = 0.0  # N·m·s/rad
    k1_n: float = 9.0  # one rotor's thrust at δ = 1 (only with actuators = "motors")
    actuators: Literal["ideal", "motors"] = "ideal"

    def __post_init__(self) -> None:
        for name in ("d1", "d2", "c1", "c2"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")
        if self.actuators not in ("ideal", "motors"):
            raise ValueError("actuators must be 'ideal' or 'motors'")


@dataclass(frozen=True)
class VisionSpec:
    """The camera frames: period (µs), Gaussian pixel noise σ (px), the camera and landmarks.

    `clip_to_image = false` keeps every landmark in front of the camera, wherever it projects:
    the unbounded image plane of a simulation that projects points (the paper gives no image
    size; docs/seed001_ibvs.md §7 says which cases need it).
    """

    period_us: int = 33_000
    noise_px: float = 0.0
    clip_to_image: bool = True
    camera: DownwardCameraSpec = field(default_factory=DownwardCameraSpec)
    landmarks_m: tuple[tuple[float, float, float], ...] = DEFAULT_LANDMARKS_W

    def __post_init__(self) -> None:
        if self.period_us <= 0:
            raise ValueError("period_us must be > 0")
        if self.noise_px < 0:
            raise ValueError("noise_px must be ≥ 0")


@dataclass(frozen=True)
class ImuSpec:
    """ʳy and ʳω for the law: "true", or "noisy" (imu.py's model with seed 002's MEMS numbers at
    the control rate, ʳy from the complementary filter with `filter_tau_s`)."""

    model: Literal["true", "noisy"] = "true"
    filter_tau_s: float = 1.0

    def __post_init__(self) -> None:
        if self.model not in ("true", "noisy"):
            raise ValueError("model must be 'true' or 'noisy'")
        if not self.filter_tau_s > 0:
            raise ValueError("filter_tau_s must be > 0")


@dataclass(frozen=True)
class IbvsCase:
    """One run: start and goal, plant, law (gains and variant), vision, IMU, timing, seed."""

    name: str = "case"
    start: Pose = field(default_factory=lambda: Pose((0.5, 0.5, 5.5), 0.2 * math.pi))
    goal: Pose = field(default_factory=Pose)
    duration_s: float = 30.0
    seed: int = 1
    control_period_us: int = 1000
    physics_dt_us: int = 250
    plant: PlantSpec = field(default_factory=PlantSpec)
    gains: SpringIbvsGains = field(default_factory=SpringIbvsGains)
    law: IbvsLawOptions = field(default_factory=IbvsLawOptions)
    vision: VisionSpec = field(default_factory=VisionSpec)
    imu: ImuSpec = field(default_factory=ImuSpec)

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError("duration_s must be > 0")
        if self.control_period_us <= 0:
            raise ValueError("control_period_us must be > 0")
        if self.physics_dt_us <= 0 or self.control_period_us % self.physics_dt_us:
            raise ValueError("physics_dt_us must divide control_period_us")
        if self.vision.period_us % self.control_period_us:
            raise ValueError("vision.period_us must be a multiple of control_period_us")


@dataclass
class IbvsLog:
    """Arrays at every control period (paper frame), the frames' image points, the outcome."""

    t_s: np.ndarray
    position_m: np.ndarray  # (n, 3), world z up
    euler_rad: np.ndarray  # (n, 3): θ1 roll, θ2 pitch, θ3 yaw (paper's Z–Y–X)
    tilt_rad: np.ndarray  # (n,)
    ds: np.ndarray  # (n, 4): Δx_n, Δy_n, Δa_n, Δα held from the last frame
    thrust_n: np.ndarray  # (n,)
    torque_nm: np.ndarray  # (n, 3), body (paper)
    frame_t_s: np.ndarray  # (k,)
    frame_uv: np.ndarray  # (k, n_landmarks, 2) pixels
    goal: Pose
    outcome: str  # "completed", or why the run stopped
    frames_missed: int

    @property
    def position_error_m(self) -> np.ndarray:
        """p − p_goal, (n, 3)."""
        return self.position_m - np.asarray(self.goal.position_m)

    @property
    def orientation_error_rad(self) -> np.ndarray:
        """(θ1, θ2, θ3 − θ3*) with the yaw error wrapped to (−π, π]."""
        e = self.euler_rad.copy()
        e[:, 2] = np.angle(np.exp(1j * (e[:, 2] - self.goal.yaw_rad)))
        return e


def _paper_euler(R_WB: np.ndarray) -> tuple[float, float, float]:
    """(θ1, θ2, θ3) = (roll φ, pitch θ, yaw ψ) of R_WB = R_z(ψ) R_y(θ) R_x(φ), paper frame."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R_WB[2, 0]))))
    return (math.atan2(float(R_WB[2, 1]), float(R_WB[2, 2])), pitch,
            math.atan2(float(R_WB[1, 0]), float(R_WB[0, 0])))


def landmark_points(case: IbvsCase, R_WB: np.ndarray, p_WB: np.ndarray,
                    rng: np.random.Generator | None = None):
    """The frame the camera gives at a body pose (paper frame): a LandmarkView in pixels."""
    cam = case.vision.camera.camera()
    L = np.asarray(case.vision.landmarks_m, dtype=float)
    if rng is not None and case.vision.noise_px > 0:
        return noisy_landmark_points(cam, L, R_WB, p_WB, case.vision.noise_px, rng)
    return project_landmarks(cam, L, R_WB, p_WB)


def _yaw_R(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def goal_image(case: IbvsCase) -> np.ndarray:
    """The landmarks' pixels (noise-free) seen from the goal pose, level: the desired view."""
    view = landmark_points(case, _yaw_R(case.goal.yaw_rad), np.asarray(case.goal.position_m))
    if not (view.all_visible or not case.vision.clip_to_image
            and np.all(np.isfinite(view.uv))):
        raise ValueError("the landmarks are not all in the image at the goal pose")
    return view.uv


def run_case(case: IbvsCase) -> IbvsLog:
    """Fly one case; stops early (with the reason in `outcome`) if the law or the plant leaves
    its domain or the landmarks leave the image for a second."""
    rng = np.random.default_rng(case.seed)
    r_imu, r_cam = rng.spawn(2)
    ps = case.plant
    params = ozawa_chaumette(ps.d1, ps.d2, k1_n=ps.k1_n, c1=ps.c1, c2=ps.c2)
    plant = Quadrotor(params, case.physics_dt_us)
    substeps = case.control_period_us // case.physics_dt_us
    plant.reset(0, paper_to_ned(case.start.position_m), (0.0, 0.0, -case.start.yaw_rad))
    cam = case.vision.camera.camera()
    desired = desired_view(normalised_points(cam, goal_image(case)), case.goal.position_m[2])
    ctrl = SpringIbvsController(desired, case.gains, case.law)
    imu = Imu(quadrotor_imu_params(rate_hz=1e6 / case.control_period_us), r_imu) \
        if case.imu.model == "noisy" else None
    gfilter = GravityDirectionFilter(case.imu.filter_tau_s)
    dt = case.control_period_us * 1e-6
    n_ticks = int(round(case.duration_s * 1e6)) // case.control_period_us + 1
    n_l = len(case.vision.landmarks_m)
    T = np.zeros(n_ticks)
    P = np.zeros((n_ticks, 3))
    E = np.zeros((n_ticks, 3))
    TILT = np.zeros(n_ticks)
    DS = np.zeros((n_ticks, 4))
    F = np.zeros(n_ticks)
    TAU = np.zeros((n_ticks, 3))
    frame_t: list[float] = []
    frame_uv: list[np.ndarray] = []
    missed = 0
    missed_run_us = 0
    outcome = "completed"
    k_done = 0
    for k in range(n_ticks):
        t_us = k * case.control_period_us
        x = plant.x
        R_WB = zup_rotation_to_ned(euler_zyx_to_R(x[8], x[7], x[6]))  # paper body → world
        p_WB = np.array(ned_to_paper((x[0], x[1], x[2])))
        omega_true = np.array([x[9], -x[10], -x[11]])  # FRD → paper body
        y_true = gravity_direction(R_WB)
        if imu is not None:
            s = imu.sample(t_us, [x[9], x[10], x[11]], list(plant.specific_force),
                           ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
            gyro = np.array([s.gyro_rad_s[0], -s.gyro_rad_s[1], -s.gyro_rad_s[2]])
            accel = np.array([s.accel_m_s2[0], -s.accel_m_s2[1], -s.accel_m_s2[2]])
            y = gfilter.update(dt, gyro, accel)
            omega = gyro
        else:
            y, omega = y_true, omega_true
        if t_us % case.vision.period_us == 0:
            view = landmark_points(case, R_WB, p_WB, r_cam)
            seen = view.all_visible if case.vision.clip_to_image \
                else bool(np.all(np.isfinite(view.uv)))
            if seen:
                ctrl.frame(t_us, normalised_points(cam, view.uv), y)
                frame_t.append(t_us * 1e-6)
                frame_uv.append(view.uv.copy())
                missed_run_us = 0
            else:
                missed += 1
                missed_run_us += case.vision.period_us
                if ctrl.terms is None or missed_run_us >= 1_000_000:
                    outcome = f"landmarks out of the image at t = {t_us * 1e-6:.3f} s"
                    break
        try:
            cmd = ctrl.command(y, omega)
        except ValueError as e:
            outcome = f"law left its domain at t = {t_us * 1e-6:.3f} s: {e}"
            break
        tau = cmd.torque_nm
        plant.set_wrench(cmd.thrust_n, float(tau[0]), -float(tau[1]), -float(tau[2]),
                         ideal=ps.actuators == "ideal")
        T[k] = t_us * 1e-6
        P[k] = p_WB
        E[k] = _paper_euler(R_WB)
        TILT[k] = math.acos(max(-1.0, min(1.0, -float(y_true[2]))))
        DS[k] = (*cmd.ds_h, *cmd.ds_v)
        F[k] = cmd.thrust_n
        TAU[k] = tau
        k_done = k + 1
        if k + 1 < n_ticks:
            try:
                for _ in range(substeps):
                    plant.step()
            except ValueError as e:
                outcome = f"plant left its domain at t = {t_us * 1e-6:.3f} s: {e}"
                break
    n = k_done
    uv = np.array(frame_uv) if frame_uv else np.zeros((0, n_l, 2))
    return IbvsLog(T[:n], P[:n], E[:n], TILT[:n], DS[:n], F[:n], TAU[:n], np.array(frame_t),
                   uv, case.goal, outcome, missed)


# -- the cases as data -------------------------------------------------------------------------
def case_from_table(table: dict[str, Any], name: str = "case") -> IbvsCase:
    """An `IbvsCase` from a TOML table (schema: configs/ozawa/README.md); bad keys are named."""
    table = dict(table)
    table.setdefault("name", name)
    return build(IbvsCase, table)


def load_case(path: str | Path, **overrides: Any) -> IbvsCase:
    """Read configs/ozawa/caseN.toml; keyword overrides replace top-level fields after."""
    p = Path(path)
    case = case_from_table(load_toml(p), p.stem)
    return replace(case, **overrides) if overrides else case
