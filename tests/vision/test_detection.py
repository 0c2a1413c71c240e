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
