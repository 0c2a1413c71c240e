"""Target detection: 8 vertices to sub-pixel accuracy, in contract order, or a clear reason."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.scene import SceneColours, TargetScene
from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
from groundstation.vision.detection import DetectionResult, detect_target_vertices
from protocol.frames import euler_zyx_to_R

HOVER = np.array([0.0, 1.40, 0.60])
LEVEL = np.eye(3)


def poses(n: int, seed: int, ang: float = 0.12, pos: float = 0.12):
    """Hover plus n deterministic perturbed poses that keep the target in view."""
    rng = np.random.default_rng(seed)
    out = [(LEVEL, HOVER)]
    for _ in range(n):
        psi, th, ph = rng.uniform(-ang, ang, 3)
        out.append((euler_zyx_to_R(psi, th, ph), HOVER + rng.uniform(-pos, pos, 3)))
    return out


def rms_error(rig: StereoRig, n: int = 12, seed: int = 1, truth: str = "true",
              with_lens: bool = False) -> tuple[float, float]:
    errs = []
    rng = np.random.default_rng(seed)
    for R, p in poses(n, seed):
        r = rig.render_pair_with_truth(R, p, rng)
        for img, cam, tru, drawn in ((r.left, rig.left, r.left_true_px, r.left_drawn_px),
                                     (r.right, rig.right, r.right_true_px, r.right_drawn_px)):
            K, D = (cam.K, cam.dist) if with_lens else (None, None)
            det = detect_target_vertices(img, K, D)
            assert det.found, det.reason
            assert det.reason == "ok"
            ref = tru if truth == "true" else drawn
            errs.append(np.linalg.norm(det.vertices_px - ref, axis=1))
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e ** 2))), float(e.max())


def test_clean_renders_are_located_far_below_a_tenth_of_a_pixel() -> None:
    rms, worst = rms_error(StereoRig.paper_default())
    assert rms < 0.01  # measured ≈ 0.001 px: the limit is the 8-bit quantisation
    assert worst < 0.02


def test_hover_vertices_in_contract_order_in_both_images() -> None:
    rig = StereoRig.paper_default()
    r = rig.render_pair_with_truth(LEVEL, HOVER, np.random.default_rng(0))
    dl = detect_target_vertices(r.left)
    dr = detect_target_vertices(r.right)
    # Vertex k in both images is target vertex k (the contract order of protocol.target).
    np.testing.assert_allclose(dl.vertices_px, r.left_true_px, atol=0.01)
    np.testing.assert_allclose(dr.vertices_px, r.right_true_px, atol=0.01)
    # Same rows in both images (rectified rig), disparity f·B/Z = 300·0.12/1.35.
    np.testing.assert_allclose(dl.vertices_px[:, 1], dr.vertices_px[:, 1], atol=0.01)
    np.testing.assert_allclose(dl.vertices_px[:, 0] - dr.vertices_px[:, 0], 26.6667, atol=0.01)
    assert dl.vertices_px.dtype == np.float64 and dl.vertices_px.shape == (8, 2)


def test_ordering_survives_roll() -> None:
    rig = StereoRig.paper_default()
    for phi in (-0.5, 0.5):  # ±29° of image rotation: "TL" is still the top-left-most corner
        R = euler_zyx_to_R(0.0, phi, 0.0)  # θ about body y = the optical axis
        r = rig.render_pair_with_truth(R, HOVER, np.random.default_rng(0))
        for img, tru in ((r.left, r.left_true_px), (r.right, r.right_true_px)):
            det = detect_target_vertices(img)
            assert det.found, det.reason
            np.testing.assert_allclose(det.vertices_px, tru, atol=0.02)


@pytest.mark.parametrize("distance", [0.9, 2.5, 4.0])
def test_near_and_far_targets(distance: float) -> None:
    """From 0.9 m (target 130 px wide) to 4 m (30 px wide: the mask is redone at full
    resolution around it)."""
    rig = StereoRig.paper_default(RenderOptions(image_noise=2.0))
    R = euler_zyx_to_R(0.05, 0.02, -0.03)
    errs = []
    for seed in range(3):
        r = rig.render_pair_with_truth(R, np.array([0.02, distance, 0.6]),
                                       np.random.default_rng(seed))
        det = detect_target_vertices(r.left)
        assert det.found, det.reason
        errs.append(np.linalg.norm(det.vertices_px - r.left_true_px, axis=1))
    assert np.sqrt(np.mean(np.square(errs))) < 0.05


def test_too_far_is_too_small() -> None:
    img = render_left(LEVEL, np.array([0.0, 10.0, 0.6]))  # target 12 px wide
    not_found(detect_target_vertices(img), "too small")


def test_sensor_noise_blur_and_exposure() -> None:
    rms, _ = rms_error(StereoRig.paper_default(RenderOptions(image_noise=2.0)), n=6)
    assert rms < 0.05
    rms, _ = rms_error(StereoRig.paper_default(RenderOptions(image_noise=5.0, blur_sigma_px=1.0)),
                       n=6)
    assert rms < 0.1
    rms, _ = rms_error(StereoRig.paper_default(RenderOptions(brightness_gain=0.5,
                                                             brightness_offset=10.0)), n=4)
    assert rms < 0.01


def test_pixel_noise_is_measured_where_the_vertices_were_drawn() -> None:
    rig = StereoRig.paper_default(RenderOptions(pixel_noise_px=0.5))
    rms_drawn, _ = rms_error(rig, n=6, truth="drawn")
    rms_true, _ = rms_error(rig, n=6, truth="true")
    assert rms_drawn < 0.01
    assert rms_true == pytest.approx(0.5 * np.sqrt(2), rel=0.25)  # σ per axis, √2·σ in 2-D


def test_lens_distortion_is_handled_with_the_camera_model() -> None:
    base = StereoRig.paper_default()
    D = np.array([-0.15, 0.05, 0.001, -0.001, 0.0])

    def cam(c: PinholeCamera) -> PinholeCamera:
        return PinholeCamera(c.width, c.height, c.fx, c.fy, c.cx, c.cy, D, c.R_BC, c.t_BC)

    rig = StereoRig(cam(base.left), cam(base.right))
    rms_lens, _ = rms_error(rig, n=6, with_lens=True)
    rms_plain, _ = rms_error(rig, n=6, with_lens=False)
    assert rms_lens < 0.03
    assert rms_plain > 2 * rms_lens  # fitting straight lines to curved edges is worse


def test_target_drawn_with_plain_opencv_is_found() -> None:
    """An image not made by the project's renderer: cv2.projectPoints + cv2.fillPoly."""
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    R_cw = np.array([[-1.0, 0, 0], [0, 0, -1], [0, -1, 0]])  # camera looking along −y
    C = np.array([0.06, 1.35, 0.60])
    V = TargetScene().vertices_world()
    board = TargetScene().board_world()
    rvec = cv2.Rodrigues(R_cw)[0]
    tvec = -R_cw @ C
    shift = 8

    def poly(P: np.ndarray) -> np.ndarray:
        uv, _ = cv2.projectPoints(P, rvec, tvec, K, None)
        return np.rint(uv.reshape(-1, 2) * (1 << shift)).astype(np.int32)

    uv, _ = cv2.projectPoints(V, rvec, tvec, K, None)
    uv = uv.reshape(-1, 2)
    for line_type in (cv2.LINE_8, cv2.LINE_AA):
        img = np.full((240, 320, 3), 128, np.uint8)
        cv2.fillPoly(img, [poly(board)], (240, 240, 240), line_type, shift)
        cv2.fillPoly(img, [poly(V[:4])], (30, 30, 200), line_type, shift)
        cv2.fillPoly(img, [poly(V[4:])], (240, 240, 240), line_type, shift)
        det = detect_target_vertices(img)
        assert det.found, det.reason
        err = np.linalg.norm(det.vertices_px - uv, axis=1)
        # OpenCV's fills are not area-exact: both LINE_8 (boundary pixels included) and LINE_AA
        # grow a polygon by ~½ px per side, and the white inner rectangle drawn over the red
        # one grows too — which the detector faithfully reports. The rectangles' centres stay
        # within a fifth of a pixel.
        assert err.max() < 1.5
        for q in (slice(0, 4), slice(4, 8)):
            np.testing.assert_allclose(det.vertices_px[q].mean(axis=0), uv[q].mean(axis=0),
                                       atol=0.2)


# ------------------------------------------------------------------------------------------
# Not found: every case returns a reason, none raises
# ------------------------------------------------------------------------------------------


def render_left(R: np.ndarray, p: np.ndarray, **scene: object) -> np.ndarray:
    rig = StereoRig.paper_default(scene=TargetScene(**scene)) if scene else \
        StereoRig.paper_default()
    return rig.render_pair(R, p, np.random.default_rng(0))[0]


def not_found(det: DetectionResult, *words: str) -> None:
    assert det.vertices_px is None and not det.found
    assert det.reason.startswith("not found: ")
    for w in words:
        assert w in det.reason, det.reason


def test_target_partly_out_of_view() -> None:
    img = render_left(euler_zyx_to_R(0.42, 0.0, 0.0), HOVER)  # yawed: target crosses the edge
    not_found(detect_target_vertices(img), "border")


def test_inner_rectangle_occluded() -> None:
    rig = StereoRig.paper_default()
    r = rig.render_pair_with_truth(LEVEL, HOVER, np.random.default_rng(0))
    img = r.left.copy()
    inner = r.left_true_px[4:]
    cv2.fillPoly(img, [np.rint(inner).astype(np.int32)], (30, 30, 200))  # painted over, red
    not_found(detect_target_vertices(img), "inner")


def test_target_partly_occluded_by_an_object() -> None:
    rig = StereoRig.paper_default()
    r = rig.render_pair_with_truth(LEVEL, HOVER, np.random.default_rng(0))
    img = r.left.copy()
    x, y = np.rint(r.left_true_px[2]).astype(int)  # a grey blob over the outer BR corner
    cv2.circle(img, (int(x), int(y)), 14, (90, 90, 90), -1)
    det = detect_target_vertices(img)
    not_found(det)
    assert "quadrilateral" in det.reason or "edge" in det.reason


def test_occluders_either_leave_the_vertices_exact_or_reject_the_frame() -> None:
    """Blobs over each corner and across edges: never a wrong answer, only "not found"."""
    rig = StereoRig.paper_default()
    r = rig.render_pair_with_truth(LEVEL, HOVER, np.random.default_rng(0))
    V = r.left_true_px
    found = rejected = 0
    cases = [(tuple(int(v) for v in np.rint(V[k])), rad) for k in range(8) for rad in (4, 8)]
    cases += [((151, 85), 3), ((173, 87), 3)]  # small blobs on the top outer edge
    for (x, y), rad in cases:
        for colour in ((90, 90, 90), (240, 240, 240)):
            img = r.left.copy()
            cv2.circle(img, (x, y), rad, colour, -1)
            det = detect_target_vertices(img)
            if det.found:
                found += 1
                assert np.abs(det.vertices_px - V).max() < 0.05, ((x, y), rad, colour)
            else:
                rejected += 1
                assert det.reason.startswith("not found: ")
    assert found > 0 and rejected > 0  # both outcomes occur: small blobs are tolerated


def test_wrong_colour() -> None:
    img = render_left(LEVEL, HOVER, colours=SceneColours(outer=(200, 30, 30)))  # blue
    not_found(detect_target_vertices(img), "red")
    img = render_left(LEVEL, HOVER, colours=SceneColours(outer=(30, 180, 30)))  # green
    not_found(detect_target_vertices(img), "red")


@pytest.mark.parametrize(
    "image, word",
    [
        (np.full((240, 320, 3), 128, np.uint8), "red"),  # uniform grey
        (np.zeros((240, 320, 3), np.uint8), "red"),  # black
        (np.full((240, 320, 3), 255, np.uint8), "red"),  # white
        (np.dstack([np.zeros((240, 320)), np.zeros((240, 320)),
                    np.full((240, 320), 220)]).astype(np.uint8), "border"),  # all red
        (np.zeros((8, 8, 3), np.uint8), "small"),  # tiny
        (np.zeros((0, 0, 3), np.uint8), "small"),  # empty
        (np.full((240, 320), 128, np.uint8), "3-channel"),  # grey-scale array
        (np.zeros((240, 320, 3), np.float32), "pixel type"),  # float image
        (np.zeros((240, 320, 4), np.uint8), "3-channel"),  # BGRA
        (None, "not an image"),
    ],
)
def test_odd_images_are_not_found_without_raising(image: np.ndarray | None, word: str) -> None:
    not_found(detect_target_vertices(image), word)  # type: ignore[arg-type]


def test_random_noise_images_never_raise() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        img = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
        det = detect_target_vertices(img)
        assert det.found or det.reason.startswith("not found: ")


# ------------------------------------------------------------------------------------------
# Several images in one call, and search boxes: speed only, never a different answer
# ------------------------------------------------------------------------------------------


def _same(a: DetectionResult | None, b: DetectionResult | None, tol: float = 0.0) -> bool:
    """Same outcome; vertices equal (to `tol` px)."""
    if a is None or b is None:
        return a is b
    if a.reason != b.reason or a.found != b.found:
        return False
    return not a.found or float(np.abs(a.vertices_px - b.vertices_px).max()) <= tol


def _test_images() -> list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]:
    """Rendered views (noise, blur, lens, far and near, occluded, out of view) and odd input."""
    out: list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]] = []
    rng = np.random.default_rng(7)
    base = StereoRig.paper_default()
    D = np.array([-0.15, 0.05, 0.001, -0.001, 0.0])
    lens_rig = StereoRig(*(PinholeCamera(c.width, c.height, c.fx, c.fy, c.cx, c.cy, D, c.R_BC,
                                         c.t_BC) for c in (base.left, base.right)))
    rigs = [(StereoRig.paper_default(RenderOptions(pixel_noise_px=1.0, image_noise=2.0)), False),
            (StereoRig.paper_default(RenderOptions(image_noise=5.0, blur_sigma_px=1.0)), False),
            (lens_rig, True)]
    for k, (R, p) in enumerate(poses(5, seed=3, ang=0.2, pos=0.15)):
        rig, lens = rigs[k % 3]
        for dist in (0.0, 1.3):
            pos = p + np.array([0.0, dist, 0.0])
            r = rig.render_pair_with_truth(R, pos, rng)
            for img, cam in ((r.left, rig.left), (r.right, rig.right)):
                out.append((img, cam.K if lens else None, cam.dist if lens else None))
    occluded = out[0][0].copy()
    cv2.circle(occluded, (150, 90), 9, (90, 90, 90), -1)
    out.append((occluded, None, None))
    out.append((render_left(euler_zyx_to_R(0.42, 0.0, 0.0), HOVER), None, None))  # border
    out.append((np.full((240, 320, 3), 128, np.uint8), None, None))
    out.append((np.zeros((240, 320), np.uint8), None, None))
    return out


def test_many_images_in_one_call_equal_one_call_each() -> None:
    """The same outcomes; the vertices agree to rounding (the line fits' sums run over rows
    padded to the longest side of the batch)."""
    from groundstation.vision.detection import detect_target_vertices_many

    items = _test_images()
    single = [detect_target_vertices(img, K, D) for img, K, D in items]
    assert sum(d.found for d in single) >= 10 and sum(not d.found for d in single) >= 3
    many = detect_target_vertices_many([i[0] for i in items], [(i[1], i[2]) for i in items])
    assert all(_same(a, b, 1e-9) for a, b in zip(single, many, strict=True))
    for k in range(0, len(items) - 1, 2):  # as pairs, stopping at the first miss
        pair = detect_target_vertices_many([items[k][0], items[k + 1][0]],
                                           [items[k][1:], items[k + 1][1:]],
                                           stop_at_first_miss=True)
        assert _same(pair[0], single[k], 1e-9)
        assert _same(pair[1], single[k + 1], 1e-9) if single[k].found else pair[1] is None


def test_search_boxes_change_no_result() -> None:
    """A box around the last position, a shifted or too small one, one elsewhere, one over
    part of the target: the results are bit for bit those of the whole image."""
    from groundstation.vision.detection import detect_target_vertices_many, search_box

    rng = np.random.default_rng(8)
    for img, K, D in _test_images():
        ref = detect_target_vertices(img, K, D)
        if not isinstance(img, np.ndarray) or img.ndim != 3:
            continue
        H, W = img.shape[:2]
        boxes = [(0, 0, W, H), (int(rng.integers(0, W)), int(rng.integers(0, H)), W, H),
                 (100, 60, 140, 90), (5, 5, 40, 40)]
        if ref.found:
            v = ref.vertices_px
            boxes += [search_box(v, (W, H)), search_box(v + rng.normal(0, 5, 2), (W, H), 6, 0),
                      search_box(v[4:], (W, H), 2, 0)]  # around the inner rectangle only
        for box in boxes:
            got = detect_target_vertices_many([img], [(K, D)], search_boxes=[box])[0]
            assert _same(got, ref), (box, ref.reason, got.reason if got else None)


def test_half_resolution_box_is_the_whole_mask_cut_out() -> None:
    """The box's 2 × 2 area averages are the whole image's (even offsets), so its red mask is
    the whole mask's cut-out — what makes the box search exact."""
    from groundstation.vision.detection import DetectionParams, _red_mask

    p = DetectionParams()
    img = np.random.default_rng(9).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    full = _red_mask(cv2.resize(img, (160, 120), interpolation=cv2.INTER_AREA), p)
    x0, y0, x1, y1 = 98, 40, 250, 176
    box = _red_mask(cv2.resize(img[y0:y1, x0:x1], ((x1 - x0) // 2, (y1 - y0) // 2),
                               interpolation=cv2.INTER_AREA), p)
    np.testing.assert_array_equal(box, full[y0 // 2:y1 // 2, x0 // 2:x1 // 2])
