"""The on-board side of seed 001: the held-frame controller, its variants (b)–(d) and the
gravity-direction filter, each against something computed independently of the code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.control.ibvs_controller import (
    IbvsLawOptions,
    SpringIbvsController,
    derotated_points,
    level_rotation,
)
from firmware_sim.control.ibvs_spring import (
    SpringIbvsGains,
    desired_view,
    gravity_direction,
    spring_ibvs_control,
)
from firmware_sim.control.image_moments import DOWNWARD_CAMERA_R_CB, point_moments
from firmware_sim.estimation.gravity_direction import GravityDirectionFilter
from firmware_sim.vehicle.landmarks import DEFAULT_LANDMARKS_W
from protocol.config import ConfigError, build

L = np.asarray(DEFAULT_LANDMARKS_W)
GAINS = SpringIbvsGains()


def pinhole(R_WB: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Normalised points of the landmarks for a body pose (paper frame), written here."""
    R_WC = R_WB @ DOWNWARD_CAMERA_R_CB.T
    Xc = (L - p) @ R_WC  # rows: R_WCᵀ (X − p)
    return Xc[:, :2] / Xc[:, 2:3]


def zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


@pytest.mark.parametrize("yaw,pitch,roll", [(0.3, 0.2, -0.1), (-1.2, -0.35, 0.25),
                                            (2.0, 0.05, 0.4)])
def test_derotated_points_are_what_a_level_camera_sees(yaw, pitch, roll):
    """(b): the points turned with the roll and pitch from ʳy equal the projection by a level
    camera with the same heading at the same place — the independent pinhole above."""
    p = np.array([0.4, -0.3, 0.8])
    R = zyx(yaw, pitch, roll)
    y = gravity_direction(R)
    level = derotated_points(pinhole(R, p), y, DOWNWARD_CAMERA_R_CB)
    np.testing.assert_allclose(level, pinhole(zyx(yaw, 0.0, 0.0), p), atol=1e-12)
    # R_tilt turns ʳy back to the vertical
    np.testing.assert_allclose(level_rotation(y) @ y, [0.0, 0.0, -1.0], atol=1e-12)


def test_default_controller_is_the_printed_law():
    """With no option, `frame` + `command` is spring_ibvs_control on the same image."""
    p_goal = np.array([0.0, 0.0, 0.5])
    view = desired_view(pinhole(np.eye(3), p_goal), 0.5)
    R = zyx(0.4, 0.1, -0.05)
    pts = pinhole(R, np.array([0.2, -0.1, 0.6]))
    y, w = gravity_direction(R), np.array([0.1, -0.2, 0.3])
    ctrl = SpringIbvsController(view, GAINS)
    ctrl.frame(0, pts, y)
    a = ctrl.command(y, w)
    b = spring_ibvs_control(pts, view, y, w, GAINS)
    assert a.thrust_n == b.thrust_n
    np.testing.assert_array_equal(a.torque_nm, b.torque_nm)
    with pytest.raises(RuntimeError, match="no camera frame"):
        SpringIbvsController(view, GAINS).command(y, w)


def test_held_frame_with_fresh_imu():
    """Between frames the image terms are held; the spring and the damping use the fresh ʳy,
    ʳω: a change of ʳω alone changes τ2 by exactly −γ Δω."""
    view = desired_view(pinhole(np.eye(3), np.array([0.0, 0.0, 0.5])), 0.5)
    ctrl = SpringIbvsController(view, GAINS)
    R = zyx(0.0, 0.05, 0.0)
    ctrl.frame(0, pinhole(R, np.array([0.1, 0.0, 0.5])), gravity_direction(R))
    y = gravity_direction(R)
    a = ctrl.command(y, np.zeros(3))
    b = ctrl.command(y, np.array([0.0, 0.2, 0.0]))
    np.testing.assert_allclose(b.torque_nm - a.torque_nm, [0.0, -GAINS.gamma * 0.2, 0.0],
                               atol=1e-12)


def test_scheduled_spring_meets_the_static_tilt_condition():
    """(c): k = max(K, margin·m g a_n (1 + n_max)) from the frame's a_n and n20, n02."""
    p = np.array([0.0, 0.0, 5.5])
    view = desired_view(pinhole(np.eye(3), np.array([0.0, 0.0, 0.5])), 0.5)
    ctrl = SpringIbvsController(view, GAINS, IbvsLawOptions(spring_margin=2.0))
    pts = pinhole(np.eye(3), p)
    ctrl.frame(0, pts, gravity_direction(np.eye(3)))
    m = point_moments(pts)
    need = 2.0 * GAINS.mass_kg * GAINS.g * 5.5 * (1 + max(m.nu(2, 0), m.nu(0, 2)))
    assert ctrl.spring() == pytest.approx((need,) * 3, rel=1e-9)
    assert need > 10 * 9  # far above Table 1's K at this height
    low = SpringIbvsController(view, GAINS, IbvsLawOptions(spring_margin=1.5))
    low.frame(0, pinhole(np.eye(3), np.array([0.0, 0.0, 0.5])), gravity_direction(np.eye(3)))
    assert low.spring() == GAINS.K  # at A, 1.5·m g Z*(1 + n20*) = 9.0 < Table 1's K: K stands


def test_image_rate_is_the_filtered_difference_of_frames():
    """(d): a steady glide at v along body x moves x_n at −v; the estimate converges to it and
    u2 acts on Δs_h + τ_d·Δṡ_h."""
    view = desired_view(pinhole(np.eye(3), np.array([0.0, 0.0, 0.5])), 0.5)
    opt = IbvsLawOptions(image_rate_tau_s=0.3, image_rate_filter_hz=5.0)
    ctrl = SpringIbvsController(view, GAINS, opt)
    y = gravity_direction(np.eye(3))
    v = 0.2
    for k in range(60):  # 2 s of 33 ms frames
        ctrl.frame(k * 33_000, pinhole(np.eye(3), np.array([0.05 + v * k * 0.033, 0, 0.5])), y)
    assert ctrl.ds_h_rate == pytest.approx([-v, 0.0], abs=1e-6)
    plain = SpringIbvsController(view, GAINS)
    plain.frame(0, pinhole(np.eye(3), np.array([0.05 + v * 59 * 0.033, 0, 0.5])), y)
    a, b = ctrl.command(y, np.zeros(3)), plain.command(y, np.zeros(3))
    assert not np.allclose(a.torque_nm, b.torque_nm)
    np.testing.assert_allclose(a.ds_h, b.ds_h, atol=1e-12)  # the reported error is the image's


def test_options_name_the_bad_key():
    with pytest.raises(ConfigError, match="law.derotate"):
        build(IbvsLawOptions, {"derotate": "sideways"}, "law")
    with pytest.raises(ConfigError, match="law.spring_margin"):
        build(IbvsLawOptions, {"spring_margin": -1.0}, "law")


# ---- the gravity direction from gyro + accelerometer ----------------------------------------

def test_gravity_filter_follows_a_rotation_by_the_gyro_and_settles_on_the_accelerometer():
    """ʳẏ = ʳy × ʳω carries the estimate through a fast roll (the accelerometer, here lying,
    barely pulls it); in a steady hover it converges to −f/|f| from a wrong start, with a
    gyro bias b leaving ≈ |b|·τ of tilt error."""
    f = GravityDirectionFilter(time_constant_s=1.0)
    dt = 1e-3
    f.update(dt, np.zeros(3), [0.0, 0.0, 9.8])  # level, at rest: specific force up
    w = np.array([1.0, 0.0, 0.0])
    R = np.eye(3)
    for _ in range(300):  # 0.3 rad of roll in 0.3 s; the accelerometer keeps reading "level"
        R = R @ Rotation.from_rotvec(w * dt).as_matrix()
        y = f.update(dt, w, [0.0, 0.0, 9.8])
    err = math.degrees(math.acos(float(np.clip(y @ gravity_direction(R), -1, 1))))
    assert err < 0.3 * (1 - math.exp(-0.3)) * 57.3 + 0.5  # only the slow pull shows
    assert err > 1.0  # ... and it does pull
    bias = math.radians(0.05)
    true = gravity_direction(zyx(0.0, 0.1, -0.2))
    for _ in range(10000):
        y = f.update(dt, [bias, 0.0, 0.0], -9.8 * true)
    tilt_err = math.acos(float(np.clip(y @ true, -1, 1)))
    assert tilt_err == pytest.approx(bias * 1.0, rel=0.05)


def test_gravity_filter_refuses_free_fall():
    with pytest.raises(ValueError, match="free fall"):
        GravityDirectionFilter().update(1e-3, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="time_constant_s"):
        GravityDirectionFilter(0.0)
