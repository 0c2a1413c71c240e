"""Seed 003's landing pad (protocol.landing_pad) and its renderer (firmware_sim/vehicle/pad_scene).

The rasteriser is checked against what it did not produce: the shoelace area of each polygon,
scene.py's independent half-plane coverage (exact along edges of convex polygons, and
everywhere for axis-aligned rectangles), and a 32× supersampled cv2.fillPoly of the H.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from firmware_sim.vehicle.pad_scene import (
    PadCamera,
    PadScene,
    down_camera,
    polygon_coverage,
    render_pad_view,
)
from firmware_sim.vehicle.scene import coverage_at
from protocol.frames import euler_zyx_to_R
from protocol.landing_pad import H_CONVEX_PATTERN, LandingPadGeometry
from tests.groundstation.pad_views import documented_pad_points, pinhole, pose_over_pad


def _shoelace(P: np.ndarray) -> float:
    x, y = P[:, 0], P[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - np.roll(x, -1) @ y))


def _lines_within(P: np.ndarray, xs: np.ndarray, ys: np.ndarray, r: float) -> np.ndarray:
    """How many of polygon P's edge *lines* pass within r of each pixel centre."""
    A, B = P, np.roll(P, -1, axis=0)
    D = B - A
    n = np.column_stack([-D[:, 1], D[:, 0]]) / np.hypot(D[:, 0], D[:, 1])[:, None]
    dist = np.abs((xs[..., None] - A[:, 0]) * n[:, 0] + (ys[..., None] - A[:, 1]) * n[:, 1])
    return (dist < r).sum(-1)


def test_pad_contract_matches_the_documented_geometry():
    pad = LandingPadGeometry()
    np.testing.assert_allclose(pad.features_pad(), documented_pad_points(), atol=1e-15)
    assert pad.clearance_m() == pytest.approx(0.04)
    # the H's convex/reflex pattern, from the documented points (clockwise seen from above:
    # in (y, −x) "map" coordinates with y down on screen a right turn is a positive cross)
    H = documented_pad_points()[4:16, :2]
    S = np.column_stack([H[:, 1], -H[:, 0]])
    a, b = S - np.roll(S, 1, axis=0), np.roll(S, -1, axis=0) - S
    assert tuple(bool(v) for v in (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0)) == \
        H_CONVEX_PATTERN
    # no half-turn symmetry: rotating the pattern by 180° does not map it onto itself
    P = documented_pad_points()[:, :2]
    assert np.abs(np.sort(-P, axis=0) - np.sort(P, axis=0)).max() > 0.1


def test_pad_placement_yaw_and_centre():
    pad = LandingPadGeometry(centre_m=(1.0, -2.0, 0.0), yaw_rad=math.pi / 2)
    W = pad.features_world()
    # pad x (front) points east after a quarter turn: the front-left corner (0.3, −0.3)
    np.testing.assert_allclose(W[0], [1.0 + 0.3, -2.0 + 0.3, 0.0], atol=1e-12)
    assert pad.distance_to_plane([0.0, 0.0, -3.0]) == pytest.approx(3.0)


@pytest.mark.parametrize("kwargs, word", [
    (dict(side_m=0.0), "side_m"),
    (dict(stroke_m=0.2), "bars"),
    (dict(h_width_m=0.7), "inside the pad"),
    (dict(marker_centre_m=(0.0, 0.1)), "marker"),
    (dict(marker_centre_m=(0.10, 0.29)), "marker"),
])
def test_bad_pad_geometry_is_an_error_naming_it(kwargs, word):
    with pytest.raises(ValueError, match=word):
        LandingPadGeometry(**kwargs)


def test_coverage_is_exact_area_for_arbitrary_polygons():
    rng = np.random.default_rng(3)
    W, H = 64, 48
    xs, ys = np.meshgrid(np.arange(W), np.arange(H))
    for _ in range(20):
        n = int(rng.integers(5, 11))
        gaps = rng.uniform(0.3, 1.0, n)
        ang = np.cumsum(gaps / gaps.sum() * 2 * np.pi)  # every gap < π: simple, star-shaped
        rad = rng.uniform(4, 18, n)  # non-convex in general
        P = rng.uniform(18, 30, 2) + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        if rng.random() < 0.5:
            P = P[::-1]  # either winding
        cov = polygon_coverage([P], W, H)
        assert cov.sum() == pytest.approx(_shoelace(P), abs=1e-9)
        assert cov.min() > -1e-12 and cov.max() < 1 + 1e-12
        # convex hull: equal to scene.py's product of half-plane coverages wherever one edge
        # line crosses the pixel (to 1e-6: scene.py clamps |n_y| ≥ 1e-9)
        hull = cv2.convexHull(P.astype(np.float32)).reshape(-1, 2).astype(float)
        hull = P[[int(np.argmin(np.hypot(*(P - h).T))) for h in hull]]
        cov_h = polygon_coverage([hull], W, H)
        ref = coverage_at(hull, xs, ys)
        far = _lines_within(hull, xs, ys, 0.75) <= 1
        assert np.abs(cov_h - ref)[far].max() < 1e-6


def test_coverage_of_rectangles_is_exact_at_corners_too():
    W, H = 40, 30
    xs, ys = np.meshgrid(np.arange(W), np.arange(H))
    R = np.array([[5.3, 4.7], [30.15, 4.7], [30.15, 21.9], [5.3, 21.9]])
    np.testing.assert_allclose(polygon_coverage([R], W, H), coverage_at(R, xs, ys), atol=1e-12)


def test_h_coverage_agrees_with_supersampled_fillpoly():
    W, H, S = 64, 48, 32
    pad = LandingPadGeometry()
    th = 0.4
    Rm = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    P = (pad.h_pad()[:, :2] * 110.0) @ Rm.T + [31.3, 24.6]
    cov = polygon_coverage([P], W, H)
    hi = np.zeros((H * S, W * S), np.uint8)
    pts = np.rint(((P + 0.5) * S - 0.5) * 256).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(hi, [pts], 255, cv2.LINE_8, 8)
    ref = hi.reshape(H, S, W, S).mean(axis=(1, 3)) / 255.0
    assert np.abs(cov - ref).max() < 1.5 / S  # the supersampling's own quantisation
    assert cov.sum() == pytest.approx(_shoelace(P), abs=1e-9)


def test_default_camera_is_the_seed_fov_looking_down():
    cam = down_camera()
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fx == pytest.approx(554.2563, abs=1e-4) and cam.fx == cam.fy
    # a ground point 30° off the optical axis toward the body's right is at the image's edge
    h = 2.0
    R, p = np.eye(3), np.array([0.0, 0.0, -h])
    uv = cam.project(np.array([[0.0, h * math.tan(math.radians(30)), 0.0]]), R, p)[0]
    assert uv[0] == pytest.approx(639.5, abs=1e-9) and uv[1] == pytest.approx(239.5, abs=1e-9)
    # ahead of the aircraft is up in the image
    assert cam.project(np.array([[0.5, 0.0, 0.0]]), R, p)[0, 1] < 239.5


def test_rendered_image_shows_the_pad_where_the_pinhole_puts_it():
    R, p = pose_over_pad(2.0, yaw=0.3, tilt=math.radians(12), tilt_dir=1.0)
    view = render_pad_view(down_camera(), PadScene(), R, p)
    np.testing.assert_allclose(view.corners_true_px, pinhole(R, p, documented_pad_points()),
                               atol=1e-9)
    img = view.image.astype(float)
    c = view.corners_true_px
    # inside the H (middle of the crossbar), on the pad (between border and H), outside
    mid = (c[6] + c[7] + c[12] + c[13]) / 4.0
    assert img[int(round(mid[1])), int(round(mid[0]))] == 230
    pad_pt = 0.5 * (c[0] + c[4])
    assert img[int(round(pad_pt[1])), int(round(pad_pt[0]))] == 30
    assert img[5, 5] == 128
    # exact coverage: Σ(image − ground) = A_pad·(pad − ground) + A_white·(white − pad), with
    # the areas of the projected polygons
    f = render_pad_view(down_camera(), PadScene(), R, p, float_output=True).image
    expected = (_shoelace(c[0:4]) * (30.0 - 128.0)
                + (_shoelace(c[4:16]) + _shoelace(c[16:20])) * (230.0 - 30.0))
    assert float((f.astype(np.float64) - 128.0).sum()) == pytest.approx(expected, rel=1e-5)


def test_corner_noise_moves_the_drawn_corners_and_sensor_noise_has_its_sigma():
    cam, scene = down_camera(), PadScene()
    R, p = pose_over_pad(2.5, yaw=1.0)
    noise = np.random.default_rng(1).normal(0, 1.5, (20, 2))
    v = render_pad_view(cam, scene, R, p, corner_noise_px=noise)
    np.testing.assert_allclose(v.corners_drawn_px, v.corners_true_px + noise, atol=1e-12)
    clean = render_pad_view(cam, scene, R, p, float_output=True).image
    noisy = render_pad_view(cam, scene, R, p, noise_grey=3.0, rng=np.random.default_rng(2),
                            float_output=True).image
    assert np.std(noisy - clean) == pytest.approx(3.0, rel=0.02)
    with pytest.raises(ValueError, match="rng"):
        render_pad_view(cam, scene, R, p, noise_grey=1.0)
    with pytest.raises(ValueError, match="corner_noise_px"):
        render_pad_view(cam, scene, R, p, corner_noise_px=np.zeros((12, 2)))


def test_pad_camera_is_deterministic_per_seed():
    R, p = pose_over_pad(3.0, yaw=2.0)
    a = [PadCamera(seed=5, corner_noise_px=1.0).render(R, p) for _ in range(2)]
    b = PadCamera(seed=6, corner_noise_px=1.0).render(R, p)
    assert np.array_equal(a[0].image, a[1].image)
    np.testing.assert_array_equal(a[0].corners_drawn_px, a[1].corners_drawn_px)
    assert not np.array_equal(a[0].image, b.image)
    cam = PadCamera(seed=5)
    f1, f2 = cam.render(R, p), cam.render(R, p)  # fresh sensor noise every frame
    assert not np.array_equal(f1.image, f2.image)


def test_pad_behind_or_beside_the_camera_renders_plain_ground():
    cam, scene = down_camera(), PadScene()
    # upside down: the pad is behind the camera
    R = np.diag([1.0, -1.0, -1.0])
    v = render_pad_view(cam, scene, R, np.array([0.0, 0.0, -2.0]))
    assert np.all(v.image == 128) and np.all(np.isnan(v.corners_true_px))
    # straddling the camera's plane: 5 cm above the pad's back half, looking ahead 10° down
    R2 = euler_zyx_to_R(0.0, math.radians(80), 0.0)
    v2 = render_pad_view(cam, scene, R2, np.array([-0.25, 0.0, -0.05]))
    behind = np.isnan(v2.corners_true_px).any(axis=1)
    assert behind.any() and not behind.all()  # some corners behind the camera, some in front
    assert (v2.image == 30).any() and (v2.image == 230).any()  # pad and H drawn, clipped
    assert np.isnan(v2.corners_drawn_px[behind]).all()
