"""Seed 003's ground-station pad vision on rendered frames: the fix and the velocity against
the poses the frames were rendered from (the renderer's truth, not the estimator's)."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.landing_config import LandingConfig
from firmware_sim.landing_vehicle import pad_camera_model
from firmware_sim.vehicle.pad_scene import PadCamera, PadScene
from groundstation.landing_vision import PadVision, PadVisionParams
from protocol.frames import euler_zyx_to_R, quat_to_R


def _setup(noise_px=0.0, mount="forward"):
    cfg = LandingConfig()
    from dataclasses import replace
    cfg = replace(cfg, pad_camera=replace(cfg.pad_camera, mount=mount))
    cam = pad_camera_model(cfg)
    render = PadCamera(camera=cam, scene=PadScene(), noise_grey=0.0, seed=0)
    ref = render.render(np.eye(3), np.array([0.0, 0.0, -1.0])).image
    vis = PadVision(PadVisionParams(K=np.asarray(cam.K), R_BC=np.asarray(cam.R_BC), d0_m=1.0,
                                    correspondence_noise_px=noise_px,
                                    velocity_noise_px_s=noise_px, seed=3), ref)
    return render, vis


@pytest.mark.parametrize("mount", ["forward", "seed002"])
def test_fix_and_velocity_match_the_rendered_motion(mount):
    render, vis = _setup(mount=mount)
    # the body moves at a constant velocity and yaw rate, tilted: two frames 1/30 s apart
    v = np.array([0.3, -0.2, 0.25])
    p1 = np.array([0.4, -0.2, -2.0])
    psi_rate = 0.2
    dt = 1 / 30
    fixes = []
    for t in (0.0, dt):
        R = euler_zyx_to_R(0.3 + psi_rate * t, 0.05, -0.04)
        fix, vel = vis.process(int(round(t * 1e6)), render.render(R, p1 + v * t).image)
        fixes.append((fix, vel, R, p1 + v * t))
    fix, vel, R, p = fixes[1]
    assert fix.position_m == pytest.approx(p, abs=0.01)
    assert quat_to_R(fix.quaternion) == pytest.approx(R, abs=3e-3)
    assert fix.distance_m == pytest.approx(-p[2], rel=2e-3)
    assert vel is not None and vel.t_us == int(round(dt * 1e6)) // 2
    # the differential estimate: the velocity at the mid-time (angular rate adds little)
    assert vel.velocity_m_s == pytest.approx(v, abs=0.03)
    assert fixes[0][1] is None  # one frame gives no velocity


def test_noise_on_the_correspondences_is_seeded_and_moves_the_fix():
    render, _ = _setup()
    img = render.render(euler_zyx_to_R(0.2, 0, 0), np.array([0.1, 0.1, -1.5])).image
    outs = []
    for _ in range(2):
        _, vis = _setup(noise_px=2.0)
        outs.append(vis.process(0, img)[0].position_m)
    assert outs[0] == outs[1]  # same seed, same noise
    _, clean = _setup()
    p0 = np.array(clean.process(0, img)[0].position_m)
    assert 0.002 < np.linalg.norm(np.array(outs[0]) - p0) < 0.3


def test_no_pad_no_fix():
    render, vis = _setup()
    # straight above the pad at 0.4 m: it overflows the image
    fix, vel = vis.process(0, render.render(np.eye(3), np.array([0.0, 0.0, -0.4])).image)
    assert fix is None and vel is None and vis.stats.not_found == 1
    with pytest.raises(ValueError, match="reference image shows no pad"):
        PadVision(vis.p, np.zeros((480, 640), np.uint8))
