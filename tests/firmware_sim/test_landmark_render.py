"""Seed 001's "rendered images" source: landmark discs drawn into the camera's image and found
again by blob detection, against the exact projections of their centres; and the closed loop
flown on rendered frames against the same flight on projected points."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.vehicle.image_model import RenderOptions
from firmware_sim.vehicle.landmark_render import detect_landmarks, label_like, render_landmarks
from firmware_sim.vehicle.landmarks import (
    DEFAULT_LANDMARKS_W,
    DownwardCameraSpec,
    project_landmarks,
)
from protocol.config import ConfigError
from tools.ibvs_harness import Pose, case_from_table, load_case, run_case

CAM = DownwardCameraSpec().camera()
L = np.asarray(DEFAULT_LANDMARKS_W)
CASES = Path(__file__).resolve().parents[2] / "configs" / "ozawa"


def pose(p, rpy):
    return Rotation.from_euler("xyz", rpy).as_matrix(), np.asarray(p, dtype=float)


@pytest.mark.parametrize("p, rpy, tol_px", [
    ((0.0, 0.0, 0.5), (0.0, 0.0, 0.0), 0.02),  # level: each disc images to a disc
    ((0.05, -0.03, 0.5), (0.05, -0.03, 0.3), 0.1),
    ((0.1, 0.1, 0.6), (0.1, 0.0, -0.2), 0.1),
])
def test_detected_centroids_are_the_projected_centres(p, rpy, tol_px):
    """Within a tenth of a pixel at tilts to 6° (the perspective offset of a disc's centroid
    is (r/Z)²-small for r = 3 cm at 0.5 m), a fiftieth when level."""
    R, t = pose(p, rpy)
    found = detect_landmarks(render_landmarks(CAM, L, R, t, 0.03), len(L))
    assert found is not None
    ref = project_landmarks(CAM, L, R, t).uv
    np.testing.assert_allclose(label_like(found, ref), ref, atol=tol_px)


def test_a_landmark_off_the_sensor_loses_the_frame():
    R, t = pose((0.4, 0.0, 0.5), (0.0, 0.0, 0.0))  # the +x pair falls off the image
    assert not project_landmarks(CAM, L, R, t).all_visible
    assert detect_landmarks(render_landmarks(CAM, L, R, t, 0.03), len(L)) is None


def test_pixel_noise_moves_the_detected_centroids_by_sigma():
    """2 px on each disc's centre (the paper's noise) comes out of the detector as 2 px: the
    per-axis σ of 60 frames' centroid errors within 25 %, with sensor noise of 2 grey levels."""
    R, t = pose((0.0, 0.0, 0.5), (0.0, 0.0, 0.0))
    ref = project_landmarks(CAM, L, R, t).uv
    rng = np.random.default_rng(3)
    opt = RenderOptions(pixel_noise_px=2.0, image_noise=2.0)
    err = []
    for _ in range(60):
        found = detect_landmarks(render_landmarks(CAM, L, R, t, 0.03, opt, rng), len(L))
        assert found is not None
        err.append(label_like(found, ref) - ref)
    sd = np.std(np.concatenate(err), axis=0)
    assert np.all(np.abs(sd / 2.0 - 1.0) < 0.25), sd


def test_the_loop_flies_on_rendered_frames_as_on_projected_points():
    """4 s from 2 cm off A (case 1's law and plant, the 320 × 240 image): on rendered frames
    the vehicle converges as it does on projected points — the two paths within 1 mm."""
    base = load_case(CASES / "case1.toml", start=Pose((0.02, 0.0, 0.5), 0.0), duration_s=4.0)
    projected = run_case(replace(base, vision=replace(base.vision, clip_to_image=True)))
    rendered = run_case(replace(base, vision=replace(base.vision, clip_to_image=True,
                                                     source="rendered")))
    assert rendered.outcome == "completed" and rendered.frames_missed == 0
    assert abs(rendered.position_error_m[-1, 0]) < 0.5 * 0.02
    assert np.max(np.abs(rendered.position_m - projected.position_m)) < 1e-3
    assert len(rendered.frame_t_s) == len(projected.frame_t_s) == 122


def test_rendered_source_needs_a_bounded_image():
    with pytest.raises(ConfigError, match="vision"):
        case_from_table({"vision": {"source": "rendered", "clip_to_image": False}})
    with pytest.raises(ConfigError, match="vision.source"):
        case_from_table({"vision": {"source": "drawn"}})
    assert math.isfinite(case_from_table({"vision": {"source": "rendered"}}).vision
                         .landmark_radius_m)
