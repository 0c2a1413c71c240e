"""The quadrotor's downward camera as images (`firmware_sim.quadrotor.image_camera`): the patch
rendered by the camera rig's exact-area renderer and measured with OpenCV's moments agrees
with the seed's pixel model (`DownCamera`, itself checked against cv2.projectPoints) — the
centroid (55)–(56), the size ε_s of (72) and the heading (57) — and says "not in view" exactly
when the model does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.quadrotor.image_camera import ImageDownCamera, ImageNoise, down_camera
from firmware_sim.vehicle.quadrotor_sensors import (
    DownCamera,
    DownCameraParams,
    TargetPatch,
    project_to_down_camera,
)

EXACT = DownCameraParams(pixel_noise_px=0.0, size_noise_px=0.0, heading_noise_rad=0.0)


def test_the_pinhole_is_mounted_as_the_seeds_camera():
    cam = down_camera(EXACT)
    rng = np.random.default_rng(0)
    for _ in range(20):
        point = (rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0)
        pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), -rng.uniform(3, 9))
        euler = (*rng.uniform(-0.2, 0.2, 2), rng.uniform(-3, 3))
        ex, ey, depth = project_to_down_camera(point, pose, tuple(euler), EXACT.f_px)
        from protocol.frames import euler_zyx_to_R

        R = euler_zyx_to_R(euler[2], euler[1], euler[0])
        uv = cam.project(np.array([point]), R, np.array(pose))[0]
        assert uv == pytest.approx((ex + cam.cx, ey + cam.cy), abs=1e-6)


@pytest.mark.parametrize("noise", [0.0, 2.0])
def test_the_measured_patch_agrees_with_the_pixel_model(noise):
    model = DownCamera(EXACT, TargetPatch(), np.random.default_rng(1))
    image = ImageDownCamera(EXACT, TargetPatch(), np.random.default_rng(2), ImageNoise(noise))
    rng = np.random.default_rng(3)
    errs, none = [], 0
    for _ in range(80):
        pose = (rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), -rng.uniform(4, 10))
        euler = (*rng.uniform(-0.15, 0.15, 2), rng.uniform(-3, 3))
        heading = rng.uniform(-3, 3)
        a = model.sample(0, pose, tuple(euler), (0.0, 0.0), heading)
        b = image.sample(0, pose, tuple(euler), (0.0, 0.0), heading)
        assert (a is None) == (b is None)
        if a is None:
            none += 1
            continue
        errs.append((b.eps_x_px - a.eps_x_px, b.eps_y_px - a.eps_y_px,
                     b.eps_s_px - a.eps_s_px,
                     math.remainder(b.heading_rad - a.heading_rad, 2 * math.pi)))
    e = np.array(errs)
    assert len(e) >= 50 and none >= 3  # both cases met
    rms = np.sqrt((e ** 2).mean(axis=0))
    assert rms[0] <= 0.2 and rms[1] <= 0.2 and np.abs(e[:, :2]).max() <= 0.6  # px
    assert rms[2] <= 0.1 and abs(e[:, 2].mean()) <= 0.03  # size: unbiased (half-way edges)
    assert rms[3] <= 0.02 and np.abs(e[:, 3]).max() <= 0.06  # rad


def test_an_image_is_what_the_camera_sees():
    image = ImageDownCamera(EXACT, TargetPatch(), np.random.default_rng(2), ImageNoise(0.0))
    m = image.sample(0, (0.0, 0.0, -6.0), (0.0, 0.0, 0.0), (0.0, 0.0), 0.0)
    img = image.last_image
    assert img is not None and img.shape == (480, 640)
    side_px = EXACT.f_px * 0.5 / 6.0  # 46.19 px
    # a binary mask of an axis-aligned square: whole pixels per row (±0.5 px on the side)
    assert m is not None and m.eps_s_px == pytest.approx(side_px, abs=0.5)
    assert (m.eps_x_px, m.eps_y_px) == pytest.approx((0.0, 0.0), abs=0.05)
    assert m.heading_rad == pytest.approx(math.pi / 2, abs=0.01)  # front = image −y
