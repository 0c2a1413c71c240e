"""The ground PC's per-pair job: its inlier configuration and its search boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
from groundstation.vision.detection import (
    detect_target_vertices_many,
    track_target_vertices_many,
)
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
    tracking.redetect_every = 0  # search boxes only: vertex tracking is tested below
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
        np.testing.assert_array_equal(got.fix.target_body_m, ref.fix.target_body_m)
        assert got.sighting == ref.sighting and got.sighting is not None
        assert got.cpu_ms >= got.detect_ms > 0 and got.locate_ms > 0
    assert located >= len(path) - 2  # the jump out of view is not located
    assert tracking.frames == len(path) and tracking.located == located
    assert math.isnan(VisionProcessor(calib, target).process(
        0, np.zeros((240, 320, 3), np.uint8), np.zeros((240, 320, 3), np.uint8)).locate_ms)


def test_tracking_is_as_accurate_as_full_detection_and_redetects_every_second() -> None:
    """Pair-to-pair vertex tracking is a shortcut, not another estimator: along a hover (image
    noise 2 grey levels) its vertices are as close to the drawn ones as a full detection's
    (RMS within 10 %, both ~0.03 px), most pairs are tracked, and a full detection still runs
    at least every 18 pairs."""
    rig = StereoRig.paper_default(RenderOptions(pixel_noise_px=0.5, image_noise=2.0))
    calib, target = rig.calibration(), TargetGeometry()
    tracking, cold = VisionProcessor(calib, target), VisionProcessor(calib, target)
    cold.redetect_every = 0
    rng = np.random.default_rng(5)
    n, prev = 60, None
    err_track, err_full = [], []
    for k in range(n):
        ph = 2.0 * np.pi * k * 0.055 / 4.0
        pos = HOVER + 0.016 * np.array([np.cos(ph), 0.0, np.sin(ph)])
        R = euler_zyx_to_R(0.0, math.radians(1.0) * np.sin(ph), math.radians(1.0) * np.cos(ph))
        r = rig.render_pair_with_truth(R, pos, rng)
        got, ref = tracking.process(k, r.left, r.right), cold.process(k, r.left, r.right)
        assert got.fix is not None and ref.fix is not None, k
        drawn = [r.left_drawn_px, r.right_drawn_px]
        d = detect_target_vertices_many([r.left, r.right])
        if prev is not None:
            t = track_target_vertices_many([r.left, r.right], prev)
            if t[0].found and t[1].found:
                for a, b, v in zip(t, d, drawn, strict=True):
                    err_track.append(a.vertices_px - v)
                    err_full.append(b.vertices_px - v)
        prev = [x.vertices_px for x in d]
    rms_t = float(np.sqrt(np.mean(np.square(err_track))))
    rms_f = float(np.sqrt(np.mean(np.square(err_full))))
    print(f"vertex rms vs drawn: tracked {rms_t:.4f} px, full detection {rms_f:.4f} px")
    assert len(err_track) >= 0.8 * 2 * (n - 1)
    assert rms_t <= 1.1 * rms_f + 0.005
    assert cold.tracked == 0 and cold.detected == n
    assert tracking.tracked + tracking.detected == n
    assert tracking.tracked >= 0.8 * n  # the hover moves well under a pixel per pair
    assert tracking.detected >= n // 19  # …and the full detection is never more than 1 s old


def test_tracking_lets_go_when_the_target_leaves_and_says_why() -> None:
    """A target that jumps out of view, is hidden or slides to the image edge is never
    tracked into a guess: the full detection runs and its reason is the one reported."""
    rig = StereoRig.paper_default(RenderOptions(image_noise=2.0))
    calib, target = rig.calibration(), TargetGeometry()
    vp = VisionProcessor(calib, target)
    rng = np.random.default_rng(9)
    R = euler_zyx_to_R(0.0, 0.0, 0.0)
    for k in range(3):
        assert vp.process(k, *rig.render_pair(R, HOVER, rng)).fix is not None
    left, right = rig.render_pair(R, HOVER, rng)
    blank = np.full_like(left, 255)
    res = vp.process(3, left, blank)  # the target gone from the right image
    assert res.fix is None and res.reason.startswith("right image: not found")
    assert "lost track" not in res.reason
    # Back in view: found again (detection first, then tracking).
    for k in range(4, 16):
        assert vp.process(k, *rig.render_pair(R, HOVER, rng)).fix is not None
    assert vp.tracked > 0
    # Sliding out of view to the side: never a fix from a target cut by the image edge.
    for k, dx in enumerate(np.linspace(0.0, 0.9, 40)):
        res = vp.process(100 + k, *rig.render_pair(R, HOVER + [dx, 0.0, 0.0], rng))
        if res.fix is None:
            break
    else:
        raise AssertionError("the target never left the view")
    assert "out of view" in res.reason or "not found" in res.reason
