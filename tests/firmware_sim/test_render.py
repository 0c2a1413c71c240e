"""The simulator's cameras, scene rasteriser and stereo rig (firmware_sim/vehicle)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.chessboard import Chessboard, render_chessboard_pair
from firmware_sim.vehicle.scene import (
    SceneColours,
    TargetScene,
    clip_polygon_near,
    coverage_at,
    render_convex_layers,
)
from firmware_sim.vehicle.stereo_rig import R_BODY_CAMERA_DEFAULT, RenderOptions, StereoRig
from protocol.frames import euler_zyx_to_R

HOVER = np.array([0.0, 1.40, 0.60])
LEVEL = np.eye(3)


@pytest.fixture(scope="module")
def rig() -> StereoRig:
    return StereoRig.paper_default()


def test_paper_default_calibration_is_the_scenario_convention(rig: StereoRig) -> None:
    cal = rig.calibration()
    np.testing.assert_allclose(cal.R, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(cal.T, [-0.12, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(cal.K1, [[300, 0, 160], [0, 300, 120], [0, 0, 1]])
    np.testing.assert_allclose(cal.R_BL, R_BODY_CAMERA_DEFAULT)
    np.testing.assert_allclose(cal.T_BL, [0.06, -0.05, 0.0])
    assert cal.image_size == (320, 240)
    # A point X_L in the left camera is R·X_L + T in the right one (OpenCV's layout).
    Xw = np.array([[0.1, 0.0, 0.7]])
    XL = rig.left.points_in_camera(Xw, LEVEL, HOVER)
    XR = rig.right.points_in_camera(Xw, LEVEL, HOVER)
    np.testing.assert_allclose(XR, XL @ cal.R.T + cal.T, atol=1e-12)


def test_projection_at_hover_matches_hand_computed_pinhole(rig: StereoRig) -> None:
    V = TargetScene().vertices_world()
    uvL = rig.left.project(V, LEVEL, HOVER)
    uvR = rig.right.project(V, LEVEL, HOVER)
    # Left camera at world (0.06, 1.35, 0.60), looking along −y: depth 1.35 m; image x = −world x.
    depth = 1.35
    np.testing.assert_allclose(uvL[:, 0], 160 + 300 * (0.06 - V[:, 0]) / depth, atol=1e-9)
    np.testing.assert_allclose(uvL[:, 1], 120 - 300 * (V[:, 2] - 0.60) / depth, atol=1e-9)
    np.testing.assert_allclose(uvL[:, 0] - uvR[:, 0], 300 * 0.12 / depth, atol=1e-9)  # f·B/Z
    # Contract order: outer TL is up-left of outer BR in the image.
    assert uvL[0, 0] < uvL[2, 0] and uvL[0, 1] < uvL[2, 1]


def test_rasteriser_matches_exact_area_reference_on_random_polygons() -> None:
    rng = np.random.default_rng(5)
    ys, xs = np.mgrid[0:60, 0:80]
    for _ in range(40):
        c = rng.uniform(-10, 90, 2)
        w, h = rng.uniform(1.0, 70.0, 2)
        th = rng.uniform(0, np.pi)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        P = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2 @ R.T + c
        img = render_convex_layers(80, 60, (0, 0), (0.0,), [P], [(1.0,)])[:, :, 0]
        np.testing.assert_allclose(img, coverage_at(P, xs, ys), atol=1e-6)


def test_area_coverage_is_exact_for_an_axis_aligned_rectangle() -> None:
    P = np.array([[10.3, 5.2], [40.7, 5.2], [40.7, 30.9], [10.3, 30.9]])
    img = render_convex_layers(64, 48, (0, 0), (0.0,), [P], [(1.0,)])[:, :, 0]
    assert img.sum() == pytest.approx(30.4 * 25.7, abs=1e-3)
    # Pixel 10 covers [9.5, 10.5]: 0.2 of it lies right of x = 10.3.
    assert img[20, 10] == pytest.approx(0.2, abs=1e-6)
    assert img[5, 20] == pytest.approx(0.3, abs=1e-6)  # [4.5, 5.5] ∩ [5.2, ∞)
    assert img[20, 20] == 1.0 and img[2, 20] == 0.0


def test_fast_nested_path_equals_general_path() -> None:
    c = np.array([150.0, 110.0])
    th = 0.37
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    Q = (np.array([[-50.0, -35.0], [50.0, -35.0], [50.0, 35.0], [-50.0, 35.0]]) @ R.T) + c
    polys = [(Q - c) * 1.8 + c, Q, (Q - c) * 0.5 + c]
    fills = [(240.0, 240.0, 240.0), (30.0, 30.0, 200.0), (240.0, 240.0, 240.0)]
    base = (128.0, 128.0, 128.0)
    fast = render_convex_layers(320, 240, (0, 0), base, polys, fills)
    incs = [tuple(np.subtract(f, p)) for f, p in zip(fills, [base] + fills[:-1], strict=True)]
    general = render_convex_layers(320, 240, (0, 0), base, polys, fills, incs)
    np.testing.assert_allclose(fast, general, atol=1e-3)


def test_a_pair_in_one_pass_is_each_image_rendered_alone() -> None:
    """render_target_views (both images as one canvas) gives, bit for bit, what each
    camera's own render gives — at the hover (one pass) and in two poses the one pass
    declines (close and tilted; rolled and partly out of view: each image alone)."""
    from firmware_sim.vehicle.scene import render_target_view, render_target_views

    rig = StereoRig.paper_default()
    rng = np.random.default_rng(8)
    poses = [(LEVEL, HOVER), (euler_zyx_to_R(0.3, -0.2, 0.25), HOVER + [0.1, -0.3, 0.05]),
             (euler_zyx_to_R(0.0, 0.0, 0.9), HOVER + [0.4, 0.0, 0.0])]
    for R, p in poses:
        noise = [rng.normal(0.0, 0.5, (8, 2)), rng.normal(0.0, 0.5, (8, 2))]
        pair = render_target_views(rig.cameras, rig.scene, R, p, noise)
        for cam, n, view in zip(rig.cameras, noise, pair, strict=True):
            alone = render_target_view(cam, rig.scene, R, p, n)
            assert np.array_equal(view.image, alone.image)
            assert view.image.flags.c_contiguous and view.image.shape == (240, 320, 3)
            np.testing.assert_array_equal(view.vertices_drawn_px, alone.vertices_drawn_px)


def test_nested_stacks_equal_one_render_per_stack_in_float() -> None:
    from firmware_sim.vehicle.raster import render_nested_stacks

    c = np.array([150.0, 110.0])
    fills = [(240.0, 240.0, 240.0), (30.0, 30.0, 200.0), (240.0, 240.0, 240.0)]
    stacks = []
    for th, dx in ((0.37, 0.0), (-0.2, 13.4)):
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        Q = (np.array([[-50.0, -35.0], [50.0, -35.0], [50.0, 35.0], [-50.0, 35.0]]) @ R.T) + c
        Q = Q + [dx, 0.0]
        stacks.append([(Q - c) * 1.8 + c, Q, (Q - c) * 0.5 + c])
    base = (128.0, 128.0, 128.0)
    both = render_nested_stacks(320, 240, (0, 0), base, stacks, fills, dtype=np.float32)
    for img, polys in zip(both, stacks, strict=True):
        alone = render_convex_layers(320, 240, (0, 0), base, polys, fills, dtype=np.float32)
        assert np.array_equal(img, alone)


def test_red_ring_area_and_centroid_match_the_projected_polygons(rig: StereoRig) -> None:
    R = euler_zyx_to_R(0.1, -0.05, 0.08)
    p = HOVER + np.array([0.05, 0.1, -0.04])
    view = rig.render_pair_with_truth(R, p, np.random.default_rng(0))
    img = view.left.astype(float)
    V = view.left_true_px
    # G channel: 240 on white, 30 on red → red coverage = (240 − G)/210 on the white board;
    # look only in a box around the red rectangle (the board around it is white).
    x0, y0 = np.floor(V.min(axis=0)).astype(int) - 3
    x1, y1 = np.ceil(V.max(axis=0)).astype(int) + 4
    red = np.zeros(img.shape[:2])
    red[y0:y1, x0:x1] = np.clip((240.0 - img[y0:y1, x0:x1, 1]) / 210.0, 0, 1)

    def area_centroid(q: np.ndarray) -> tuple[float, np.ndarray]:
        x, y = q[:, 0], q[:, 1]
        cr = x * np.roll(y, -1) - np.roll(x, -1) * y
        a = cr.sum() / 2
        cx = ((x + np.roll(x, -1)) * cr).sum() / (6 * a)
        cy = ((y + np.roll(y, -1)) * cr).sum() / (6 * a)
        return abs(a), np.array([cx, cy])

    a_out, c_out = area_centroid(V[:4])
    a_in, c_in = area_centroid(V[4:])
    ring = a_out - a_in
    assert red.sum() == pytest.approx(ring, abs=1.0)  # 8-bit rounding: < 1 px² in all
    ys, xs = np.mgrid[0:240, 0:320]
    centroid = np.array([(red * xs).sum(), (red * ys).sum()]) / red.sum()
    expected = (a_out * c_out - a_in * c_in) / ring
    np.testing.assert_allclose(centroid, expected, atol=0.01)


def test_true_and_drawn_vertices_with_pixel_noise(rig: StereoRig) -> None:
    sigma = 0.4
    noisy = StereoRig.paper_default(RenderOptions(pixel_noise_px=sigma))
    r = noisy.render_pair_with_truth(LEVEL, HOVER, np.random.default_rng(11))
    np.testing.assert_allclose(r.left_true_px, rig.left.project(
        TargetScene().vertices_world(), LEVEL, HOVER))
    # The documented draw order: 16 normals for the left camera, then 16 for the right.
    g = np.random.default_rng(11)
    dl, dr = g.standard_normal((8, 2)) * sigma, g.standard_normal((8, 2)) * sigma
    np.testing.assert_allclose(r.left_drawn_px - r.left_true_px, dl, atol=1e-9)
    np.testing.assert_allclose(r.right_drawn_px - r.right_true_px, dr, atol=1e-9)


def test_rendering_is_deterministic_per_seed() -> None:
    rig = StereoRig.paper_default(RenderOptions(pixel_noise_px=0.3, image_noise=2.0,
                                                blur_sigma_px=0.6, brightness_gain=0.9,
                                                brightness_offset=5.0))
    a = rig.render_pair(LEVEL, HOVER, np.random.default_rng(3))
    b = rig.render_pair(LEVEL, HOVER, np.random.default_rng(3))
    c = rig.render_pair(LEVEL, HOVER, np.random.default_rng(4))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    for img in a:
        assert img.dtype == np.uint8 and img.shape == (240, 320, 3)


def test_image_noise_has_the_requested_sigma() -> None:
    for exact in (False, True):
        rig = StereoRig.paper_default(RenderOptions(image_noise=3.0, image_noise_exact=exact))
        clean = StereoRig.paper_default().render_pair(LEVEL, HOVER, np.random.default_rng(0))[0]
        noisy = rig.render_pair(LEVEL, HOVER, np.random.default_rng(0))[0]
        diff = noisy.astype(float) - clean.astype(float)
        assert abs(diff.mean()) < 0.05
        assert diff.std() == pytest.approx(3.0, rel=0.05)  # + 8-bit rounding (1/√12 level)


def test_noise_bank_is_the_saturating_sum_of_rounded_gaussian_noise() -> None:
    """Each frame's noise is a window of i.i.d. rounded N(0, σ²) samples, added with
    saturation at 0 and 255 (the positive/negative split must not change that)."""
    from firmware_sim.vehicle.image_model import noise_bank

    sigma = 40.0  # large, so that many samples saturate at both ends
    img = np.zeros((60, 80, 3), np.uint8)
    img[:, 40:] = 255
    img[30:, :] = 128
    bank = noise_bank(sigma, img.size)
    out = bank.add_to(img, np.random.default_rng(9))
    start = int(np.random.default_rng(9).integers(0, 4 * img.size + 1))  # the same draw
    q = (bank.positive.astype(int) - bank.negative.astype(int))[start:start + img.size]
    expected = np.clip(img.astype(int) + q.reshape(img.shape), 0, 255)
    assert np.array_equal(out, expected)
    assert q.std() == pytest.approx(sigma, rel=0.03) and abs(q.mean()) < 1.0
    # Two frames read different samples at every pixel (almost surely).
    a = bank.add_to(np.full_like(img, 128), np.random.default_rng(1)).astype(int) - 128
    b = bank.add_to(np.full_like(img, 128), np.random.default_rng(2)).astype(int) - 128
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.02


def test_exposure_gain_and_offset(rig: StereoRig) -> None:
    dim = StereoRig.paper_default(RenderOptions(brightness_gain=0.5, brightness_offset=10.0))
    img = dim.render_pair(LEVEL, HOVER, np.random.default_rng(0))[0]
    assert tuple(img[5, 5]) == (74, 74, 74)  # background 128 → 0.5·128 + 10
    assert tuple(img[120, 170]) == (130, 130, 130)  # inner white 240 → 130


def test_board_behind_camera_or_outside_the_image_never_crashes(rig: StereoRig) -> None:
    poses = [
        (euler_zyx_to_R(np.pi, 0, 0), HOVER),  # turned away: scene behind the cameras
        (LEVEL, np.array([0.0, 0.02, 0.60])),  # lenses 3 cm from the board, partly behind
        (LEVEL, np.array([0.0, -0.5, 0.60])),  # behind the board plane (sees its back face)
        (euler_zyx_to_R(0.0, 0.0, 1.3), HOVER),  # rolled: board far outside the image
        (LEVEL, np.array([1.5, 1.40, 0.60])),  # slid sideways: board partly out of view
        (LEVEL, np.array([0.0, 1e-3 - 0.05, 0.60])),  # camera in the board plane's near zone
    ]
    for R, p in poses:
        left, right = rig.render_pair(R, p, np.random.default_rng(0))
        assert left.shape == (240, 320, 3) and right.dtype == np.uint8
    left, _ = rig.render_pair(*poses[0], np.random.default_rng(0))
    assert np.all(left == 128)  # nothing in front: uniform background


def test_near_plane_clipping() -> None:
    P = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    Q = clip_polygon_near(P, 0.5)
    assert np.all(Q[:, 2] >= 0.5 - 1e-12) and Q.shape[0] == 4
    assert clip_polygon_near(P * np.array([1, 1, -1]) - [0, 0, 2], 0.5).shape == (0, 3)


def test_lens_distortion_curves_edges_and_keeps_vertices_where_opencv_projects_them() -> None:
    base = StereoRig.paper_default()
    D = np.array([-0.2, 0.05, 0.0, 0.0, 0.0])
    cam = PinholeCamera(320, 240, 300.0, 300.0, 160.0, 120.0, D, base.left.R_BC, base.left.t_BC)
    rig = StereoRig(cam, cam)
    R = euler_zyx_to_R(0.0, 0.0, 0.0)
    p = HOVER + np.array([0.0, -0.45, 0.0])  # closer: the board fills more of the image
    r = rig.render_pair_with_truth(R, p, np.random.default_rng(0))
    V = TargetScene().vertices_world()
    Xc = cam.points_in_camera(V, R, p)
    uv, _ = cv2.projectPoints(Xc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, D)
    np.testing.assert_allclose(r.left_true_px, uv.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(r.left_drawn_px, r.left_true_px, atol=1e-6)
    # Barrel distortion bows the top outer edge: its midpoint lies above the chord.
    g = r.left[:, :, 1].astype(float)
    x_mid = int(round((r.left_true_px[0, 0] + r.left_true_px[1, 0]) / 2))
    col = g[:, x_mid]
    top = int(np.nonzero(col < 135)[0][0])  # first red-ish pixel from the top in that column
    y_chord = (r.left_true_px[0, 1] + r.left_true_px[1, 1]) / 2
    assert top < y_chord - 1.0


def test_wrong_colour_option_changes_the_target(rig: StereoRig) -> None:
    blue = StereoRig.paper_default(scene=TargetScene(colours=SceneColours(outer=(200, 30, 30))))
    img = blue.render_pair(LEVEL, HOVER, np.random.default_rng(0))[0]
    assert tuple(img[90, 140]) == (200, 30, 30)


def test_chessboard_corners_render_where_projected() -> None:
    rig = StereoRig.paper_default()
    board = Chessboard(pattern=(9, 6), square_m=0.025)
    R = cv2.Rodrigues(np.array([0.2, -0.15, 0.1]))[0] @ R_BODY_CAMERA_DEFAULT
    centre = np.array([4 * 0.025, 2.5 * 0.025, 0.0])
    t = np.array([0.0, -0.55, 0.0]) - R @ centre
    left, right = render_chessboard_pair(rig, board, R, t)
    assert left.dtype == np.uint8 and left.shape == (240, 320)
    found, corners = cv2.findChessboardCorners(left, (9, 6))
    assert found
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    corners = cv2.cornerSubPix(left, corners, (5, 5), (-1, -1), crit).reshape(-1, 2)
    truth = rig.left.project(board.object_points() @ R.T + t, np.eye(3), np.zeros(3))
    if np.linalg.norm(corners[0] - truth[0]) > np.linalg.norm(corners[0] - truth[-1]):
        corners = corners[::-1]
    err = np.linalg.norm(corners - truth, axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.1
