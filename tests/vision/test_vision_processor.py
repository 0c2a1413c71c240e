"""The ground PC's per-pair job: its inlier configuration and its search boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
from groundstation.vision_processor import VisionProcessor
from protocol.frames import euler_zyx_to_R
from protocol.target import TargetGeometry

HOVER = np.array([0.0, 1.40, 0.60])


def test_inlier_threshold_configuration() -> None:
    calib = StereoRig.paper_default().calibration()
    target = TargetGeometry()
    assert VisionProcessor(calib, target).inlier_threshold_px == pytest.approx(1.974, abs=1e-3)
    assert VisionProcessor(calib, target, 2.0).inlier_threshold_px == 2.0  # as the config gives
    vp = VisionProcessor(calib, target, vertex_noise_px=2.0)
    assert vp.inlier_threshold_px == pytest.approx(6.581, abs=1e-3)
    with pytest.raises(ValueError):
        VisionProcessor(calib, target, 2.0, vertex_noise_px=2.0)


def test_search_boxes_follow_the_target_and_change_no_fix() -> None:
    """A flight past the cameras — drifting, a jump, the target leaving the view and coming
    back: the processor that remembers where it last saw the target gives exactly the fixes
    of one that starts afresh every frame."""
    rig = StereoRig.paper_default(RenderOptions(pixel_noise_px=0.5, image_noise=2.0))
    calib = rig.calibration()
    target = TargetGeometry()
    tracking = VisionProcessor(calib, target)
    rng = np.random.default_rng(3)
    path = [HOVER + [0.004 * k, 0.0, -0.002 * k] for k in range(8)]
    path += [HOVER + [0.10, -0.2, 0.05], HOVER + [0.9, 0.0, 0.0], HOVER, HOVER + [-0.05, 0, 0]]
    located = 0
    for k, p in enumerate(path):
        left, right = rig.render_pair(euler_zyx_to_R(0.02 * k, 0.0, 0.0), p, rng)
        got = tracking.process(k, left, right)
        ref = VisionProcessor(calib, target).process(k, left, right)
        assert got.reason == ref.reason, k
        if ref.fix is None:
            assert got.fix is None
            continue
        located += 1
        np.testing.assert_array_equal(got.fix.position_m, ref.fix.position_m)
        np.testing.assert_array_equal(got.fix.points_m, ref.fix.points_m)
        assert got.cpu_ms >= got.detect_ms > 0 and got.locate_ms > 0
    assert located >= len(path) - 2  # the jump out of view is not located
    assert tracking.frames == len(path) and tracking.located == located
    assert math.isnan(VisionProcessor(calib, target).process(
        0, np.zeros((240, 320, 3), np.uint8), np.zeros((240, 320, 3), np.uint8)).locate_ms)
