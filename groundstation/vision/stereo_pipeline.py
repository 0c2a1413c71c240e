"""Per-frame stereo pipeline: matched target vertices in both images → one position fix.

The chain of sections II–III of the paper, for the 8 vertices of the target:

1. undistort the detected corners (if the calibration has distortion) to ideal pinhole pixels;
2. select inliers by their Sampson distance under the **calibrated** fundamental matrix
   F = K2⁻ᵀ [T]× R K1⁻¹ (eq. 8 read backwards) — not an F estimated from this frame: the
   target's vertices are coplanar, a degenerate configuration for the 7-/8-point estimators
   (see epipolar.py) — with a threshold set by the vertex noise (below);
3. move each inlier pair onto a pair of corresponding epipolar lines with the Hartley–Sturm
   optimal correction (eqs. 9–17);
4. triangulate linearly (eqs. 18–19) with P1 = K1[I|0], P2 = K2[R|T];
5. the target's gravity centre from the reconstructed vertices (pose.target_centre_from_points,
   the paper's measurement: stereo for the position, the IMU for the attitude) in the camera
   and body frames — and, as an option (`vision.pose = "6dof"`), the fit of the known target
   geometry to the vertices, turned into the aircraft's 6-DoF pose (pose.py).

On conditioning: the target is small (0.40 m) and 1.4 m away, so a 6-DoF fit cannot tell a
slight tilt of the camera from a sideways slide (which is why the default measurement is the
centre, with the rotation left to the IMU on board) — depth noise on the vertices becomes a large
lateral position error (≈ 0.11 m in x and 0.14 m in z at σ = 0.5 px at the hover point, against
≈ 2 mm / 12 mm / 1 mm with the attitude known). Pass `attitude_prior` (e.g. the IMU attitude
from the ATTITUDE telemetry) to estimate the translation only; the paper's vision supplies the
x–y position while the IMU supplies the attitude.

**Inlier rule.** Let every detected vertex coordinate carry independent N(0, σ²) noise, σ the
*vertex noise* (pixel noise plus the detector's own error, `vertex_noise_px`). For a correct
correspondence the epipolar residual x2ᵀ F x1 is, to first order, a linear function of the
four coordinates, and the Sampson distance d is that residual divided by the norm of its
gradient — so d/σ ~ |N(0, 1)|, i.e. d²/σ² ~ χ²(1 dof) (exactly so for the rectified rig,
where d is the row difference over √2). A correspondence is an inlier when
d²/σ² < χ²₁(c) for the confidence c = `INLIER_CONFIDENCE` = 0.999, i.e.

    d < τ = σ · Φ⁻¹((1 + c)/2) = 3.29 σ:

a correct pair is rejected with probability 1 − c = 0.1 %, a frame of 8 correct pairs loses any
with probability 0.8 % and is lost (3 rejections, fewer than `MIN_INLIERS` left) with
probability ≈ 6·10⁻⁸. A wrong correspondence of this target — a vertex matched to one on
another row (outer ↔ inner, top ↔ bottom: ≥ 17 px apart in rows at the hover range, a
Sampson distance ≥ 12 px) — lies beyond τ for any σ up to 3.5 px. (A mismatch along the same
row, TL ↔ TR, is invisible to any epipolar test with a horizontal baseline.) The default
σ = `DEFAULT_VERTEX_NOISE_PX` = 0.6 px gives τ = 1.97 px, the former fixed 2 px; configure σ
for the noise the cameras really have (or pass an explicit `inlier_threshold_px`). A fixed
2 px threshold at σ = 2 px is only τ = 1σ: it rejects 32 % of correct pairs and loses more
than half of the frames.

Fewer than `min_inliers` usable vertices is a clean "not found" (None), never an exception:
the estimator downstream simply has no measurement for this frame. The 6-DoF fit wants
`MIN_INLIERS` = 6; the gravity centre needs only one complete pair of opposite vertices, and
its pipeline asks for `MIN_INLIERS_CENTRE` = 4 (half the target), so that at σ = 1 px with the
default τ (≈ 2σ, 5 % of correct pairs rejected) a frame is lost with probability ≈ 2·10⁻⁵
instead of ≈ 7·10⁻³.

Speed: the Sampson distances come out of the correction's own per-point set-up
(optimal_triangulation.CorrectionFrame), which is then finished for the inliers only; the
corrected pairs, whose rays meet, are triangulated by one batched eigen-solve
(triangulation.triangulate_consistent, the same solution of eq. 18); the rig's constants
(F, P1, P2, the mount, its epipoles) are computed once per calibration.

`position_std_first_order` propagates i.i.d. pixel noise through the whole mapping (numeric
Jacobian), the bound a benchmark compares with the Monte-Carlo error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import NormalDist

import cv2
import numpy as np

from groundstation.vision.calibration import StereoCalibration
from groundstation.vision.optimal_triangulation import CorrectionFrame
from groundstation.vision.pose import (
    body_pose_from_camera_pose,
    camera_pose_from_points,
    pose_with_attitude_prior,
    position_with_known_attitude,
    target_centre_from_points,
    target_in_body,
)
from groundstation.vision.triangulation import triangulate_consistent
from protocol.target import TargetGeometry

MIN_INLIERS = 6
MIN_INLIERS_CENTRE = 4
INLIER_CONFIDENCE = 0.999  # probability that the inlier test keeps a correct correspondence
DEFAULT_VERTEX_NOISE_PX = 0.6  # assumed σ per vertex coordinate: τ = 1.97 px (module notes)
# σ of MCU1's attitude as a pose prior: its tilt is 1–2° off while the aircraft accelerates
# (pose.pose_with_attitude_prior); measured best of 0.5°…3° in the 30 s hover at 0–0.5 px.
DEFAULT_ATTITUDE_PRIOR_STD_DEG = 2.0


def inlier_threshold_for_noise(vertex_noise_px: float,
                               confidence: float = INLIER_CONFIDENCE) -> float:
    """Sampson-distance threshold τ (px) that keeps a correct correspondence with probability
    `confidence` when each vertex coordinate has N(0, σ²) noise, σ = `vertex_noise_px`:
    τ = σ·sqrt(χ²₁⁻¹(confidence)) = σ·Φ⁻¹((1 + confidence)/2) (module notes)."""
    if not (vertex_noise_px > 0 and math.isfinite(vertex_noise_px)):
        raise ValueError(f"vertex_noise_px must be finite and > 0, got {vertex_noise_px!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return vertex_noise_px * NormalDist().inv_cdf(0.5 * (1.0 + confidence))


def resolve_inlier_threshold(inlier_threshold_px: float | None,
                             vertex_noise_px: float | None = None) -> float:
    """The Sampson threshold in use: `inlier_threshold_px` when given explicitly, else the
    chi-square rule for `vertex_noise_px` (default DEFAULT_VERTEX_NOISE_PX)."""
    if inlier_threshold_px is not None:
        if vertex_noise_px is not None:
            raise ValueError("give either inlier_threshold_px or vertex_noise_px, not both")
        if not inlier_threshold_px > 0:
            raise ValueError(f"inlier_threshold_px must be > 0, got {inlier_threshold_px!r}")
        return float(inlier_threshold_px)
    return inlier_threshold_for_noise(
        DEFAULT_VERTEX_NOISE_PX if vertex_noise_px is None else vertex_noise_px)
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-10)


@dataclass(frozen=True)
class StereoFix:
    """One stereo measurement of the aircraft, in the scenario frame (paper frame, z up).

    position_m: body origin (or the left camera centre when the calibration has no mount).
    yaw_rad: ψ of R_world_body (Z–Y–X, eq. 24).
    R_world_body: the vision's 6-DoF attitude estimate (body → scenario; the left camera's
        rotation when there is no mount).
    points_m: (8, 3) reconstructed vertices in the scenario frame; NaN rows for vertices that
        were not inliers.
    inliers: number of vertices used.
    reprojection_error_px: RMS distance, over both images and all inliers, between the measured
        (undistorted) corners and the reprojections of the triangulated points.
    fundamental_residual_px: RMS Sampson distance of the inliers under the calibrated F — how
        far, in pixels, the measurements were from satisfying eq. (1).
    inlier_mask: (8,) booleans, the vertices used.
    rigid_fit_rms_m: RMS residual of the target-geometry fit to the reconstructed vertices.
    target_camera_m: the target's gravity centre in the left camera frame (OpenCV axes), from
        the complete opposite-vertex pairs among the inliers; without one, the centre of the
        fitted target (≥ 3 inliers); NaN when neither exists.
    target_body_m: the same point in the body frame (paper axes, through the mount).
    centre_pairs: how many opposite-vertex pairs gave the centre (0–4; 0 with a finite
        centre: it came from the fit).
    """

    position_m: np.ndarray
    yaw_rad: float
    R_world_body: np.ndarray
    points_m: np.ndarray
    inliers: int
    reprojection_error_px: float
    fundamental_residual_px: float
    inlier_mask: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    rigid_fit_rms_m: float = float("nan")
    target_camera_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    target_body_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    centre_pairs: int = 0


def _undistort(uv: np.ndarray, K: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Ideal pinhole pixel coordinates: cv2.undistortPoints with P = K (NaN rows stay NaN)."""
    und = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D, P=K, criteria=_UNDISTORT_CRITERIA)
    return und.reshape(-1, 2)


class _Rig:
    """Per-calibration constants (F, P1, P2, mount, distortion flag), computed once."""

    __slots__ = ("F", "P1", "P2", "R", "T", "K1", "D1", "K2", "D2", "R_BL", "T_BL", "distorted",
                 "R2", "T2")

    def __init__(self, calib: StereoCalibration) -> None:
        self.F = calib.fundamental()
        self.P1, self.P2 = calib.projection_matrices()
        self.R = np.asarray(calib.R, dtype=float)
        self.T = np.asarray(calib.T, dtype=float).reshape(3)
        self.K1 = np.asarray(calib.K1, dtype=float)
        self.K2 = np.asarray(calib.K2, dtype=float)
        self.D1 = np.asarray(calib.D1, dtype=float)
        self.D2 = np.asarray(calib.D2, dtype=float)
        self.R_BL = None if calib.R_BL is None else np.asarray(calib.R_BL, dtype=float)
        self.T_BL = None if calib.T_BL is None else np.asarray(calib.T_BL, float).reshape(3)
        self.distorted = bool(np.any(self.D1 != 0) or np.any(self.D2 != 0))
        # Depth of a left-frame point in the right camera: X·R[2] + T[2] (cheirality).
        self.R2 = self.R[2].copy()
        self.T2 = float(self.T[2])


_RIG_CACHE: list[tuple[StereoCalibration, _Rig]] = []


def _rig_for(calib: StereoCalibration) -> _Rig:
    """The rig constants of `calib`, reused while the same (frozen) calibration is passed.

    Keyed on identity: a StereoCalibration is frozen; mutating its arrays in place afterwards
    is not supported.
    """
    if _RIG_CACHE and _RIG_CACHE[0][0] is calib:
        return _RIG_CACHE[0][1]
    rig = _Rig(calib)
    _RIG_CACHE[:] = [(calib, rig)]
    return rig


def _check_points(uv: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(uv, dtype=float)
    if a.ndim == 3 and a.shape[1] == 1:
        a = a[:, 0, :]
    if a.shape != (8, 2):
        raise ValueError(f"{name} must have shape (8, 2), got {a.shape}")
    return a


def _epipolar_inliers(
    uv_left: np.ndarray, uv_right: np.ndarray, rig: _Rig, threshold_px: float,
    fixed_mask: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, CorrectionFrame | None, list[float], list[int], list[int]]:
    """Steps 1–2: the undistorted corners (xl, xr), the correction frame of the finite pairs,
    every vertex's Sampson distance (inf if not detected), the finite vertices (`rows`) and
    the inliers among them (`keep`, indices into `rows`; `fixed_mask` given: those)."""
    if rig.distorted:
        xl = _undistort(uv_left, rig.K1, rig.D1)
        xr = _undistort(uv_right, rig.K2, rig.D2)
    else:
        xl, xr = uv_left, uv_right
    finite = np.isfinite((xl + xr).sum(axis=1))  # NaN/inf anywhere in a row → not detected
    if bool(finite.all()):
        rows = list(range(8))
        frame: CorrectionFrame | None = CorrectionFrame(rig.F, xl, xr)
        d = frame.sampson_px  # type: ignore[union-attr]
    else:
        rows = np.flatnonzero(finite).tolist()
        frame = CorrectionFrame(rig.F, xl[rows], xr[rows]) if rows else None
        d = [math.inf] * 8
        for k, i in enumerate(rows):
            d[i] = frame.sampson_px[k]  # type: ignore[union-attr]
    if fixed_mask is None:
        keep = [k for k, i in enumerate(rows) if d[i] < threshold_px]  # nan compares False
    else:
        fm = np.asarray(fixed_mask, dtype=bool).tolist()
        keep = [k for k, i in enumerate(rows) if fm[i]]
    return xl, xr, frame, d, rows, keep


def _triangulated(frame: CorrectionFrame, keep: list[int], idx: list[int], rig: _Rig,
                  min_inliers: int) -> tuple[list[int], np.ndarray] | None:
    """Steps 3–4: the inliers' optimal correction (eqs. 9–17) and linear triangulation
    (eqs. 18–19) in the left-camera frame, less any vertex behind a camera (cheirality; NaN
    fails too); (vertex numbers, points) or None when too few are left."""
    x1c, x2c = frame.correct(keep)
    X_L = triangulate_consistent(rig.P1, rig.P2, x1c, x2c)
    front = ((X_L[:, 2] > 0) & (X_L @ rig.R2 + rig.T2 > 0)).tolist()
    if not all(front):
        idx = [i for i, ok in zip(idx, front, strict=True) if ok]
        if len(idx) < max(2, min_inliers):
            return None
        X_L = X_L[front]
    return idx, X_L


def _fitted_pose(
    pts_L: np.ndarray, mask: np.ndarray, X_L: np.ndarray, rig: _Rig, target: TargetGeometry,
    threshold_px: float, attitude_prior: np.ndarray | None, prior_std_rad: float,
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float, np.ndarray, np.ndarray]:
    """Step 5's option: the target's rigid fit turned into the aircraft's pose — (position,
    R_world_body, yaw, the vertices in the scenario frame, the fit's RMS, and the 6-DoF fit's
    camera centre and rotation C_L, R_wL) — with an attitude prior if given."""
    C_L, R_wL, fit_rms = camera_pose_from_points(pts_L, target, mask)
    position, R_wB, yaw = body_pose_from_camera_pose(C_L, R_wL, rig.R_BL, rig.T_BL)
    C_fit, R_fit = C_L, R_wL
    if attitude_prior is not None and prior_std_rad > 0:
        # σ of the vertex noise the threshold stands for (τ = 3.29 σ, module notes).
        sigma_px = threshold_px / NormalDist().inv_cdf(0.5 * (1.0 + INLIER_CONFIDENCE))
        mounted = rig.R_BL is not None and rig.T_BL is not None
        position, C_L, R_wL = pose_with_attitude_prior(
            pts_L, target, attitude_prior, rig.R_BL if mounted else np.eye(3),
            rig.T_BL if mounted else np.zeros(3), mask,
            _point_information(rig, X_L, sigma_px), prior_std_rad,
        )
    elif attitude_prior is not None:
        position, C_L, R_wL = position_with_known_attitude(
            pts_L, target, attitude_prior, rig.R_BL, rig.T_BL, mask
        )
    return position, R_wB, yaw, pts_L @ R_wL.T + C_L, fit_rms, C_fit, R_fit


def _locate(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    rig: _Rig,
    target: TargetGeometry,
    threshold_px: float,
    attitude_prior: np.ndarray | None = None,
    fixed_mask: np.ndarray | None = None,
    prior_std_rad: float = 0.0,
    min_inliers: int = MIN_INLIERS,
    six_dof: bool = True,
) -> StereoFix | None:
    """The pipeline body; `fixed_mask` bypasses inlier selection (for differentiation).
    With fewer than 3 inliers, or without `six_dof` when a complete opposite pair gives the
    centre, the 6-DoF fields (position, rotation, points, fit residual) are NaN."""
    xl, xr, frame, d, rows, keep = _epipolar_inliers(uv_left, uv_right, rig, threshold_px,
                                                     fixed_mask)
    if len(keep) < max(2, min_inliers) or frame is None:
        return None
    got = _triangulated(frame, keep, [rows[k] for k in keep], rig, min_inliers)
    if got is None:
        return None
    idx, X_L = got  # vertex numbers of the inliers, their points
    n_in = len(idx)
    mask = np.zeros(8, dtype=bool)
    mask[idx] = True
    pts_L = np.full((8, 3), np.nan)
    pts_L[idx] = X_L

    # Reprojection error against the measured (undistorted) corners, both images.
    h1 = X_L @ rig.P1[:, :3].T + rig.P1[:, 3]
    h2 = X_L @ rig.P2[:, :3].T + rig.P2[:, 3]
    r1 = h1[:, :2] / h1[:, 2:3] - xl[idx]
    r2 = h2[:, :2] / h2[:, 2:3] - xr[idx]
    reproj = math.sqrt(float((r1 * r1).sum() + (r2 * r2).sum()) / (2 * n_in))
    f_res = math.sqrt(sum(d[i] * d[i] for i in idx) / n_in)

    centre = target_centre_from_points(pts_L, mask)
    if centre is None:
        c_L, c_B, pairs = np.full(3, np.nan), np.full(3, np.nan), 0
    else:
        c_L, pairs = centre
        c_B = target_in_body(c_L, rig.R_BL, rig.T_BL)
    if n_in < 3 or (not six_dof and centre is not None):  # the centre only: no rigid fit
        nan3 = np.full(3, np.nan)
        return StereoFix(position_m=nan3, yaw_rad=math.nan, R_world_body=np.full((3, 3), np.nan),
                         points_m=np.full((8, 3), np.nan), inliers=n_in,
                         reprojection_error_px=reproj, fundamental_residual_px=f_res,
                         inlier_mask=mask, target_camera_m=c_L, target_body_m=c_B,
                         centre_pairs=pairs)
    position, R_wB, yaw, points_world, fit_rms, C_fit, R_fit = _fitted_pose(
        pts_L, mask, X_L, rig, target, threshold_px, attitude_prior, prior_std_rad)
    if centre is None:
        # No complete opposite pair: the fitted target's own centre (its translation in L),
        # whose error is the fit's rotation error times the inliers' offset from the centre.
        c_L = R_fit.T @ (np.asarray(target.centre_m, dtype=float) - C_fit)
        c_B = target_in_body(c_L, rig.R_BL, rig.T_BL)
    return StereoFix(position_m=position, yaw_rad=yaw, R_world_body=R_wB, points_m=points_world,
                     inliers=n_in, reprojection_error_px=reproj, fundamental_residual_px=f_res,
                     inlier_mask=mask, rigid_fit_rms_m=fit_rms, target_camera_m=c_L,
                     target_body_m=c_B, centre_pairs=pairs)


def _point_information(rig: _Rig, X_L: np.ndarray, sigma_px: float) -> np.ndarray:
    """First-order information (N, 3, 3) of triangulated points X_L (left frame) under i.i.d.
    N(0, σ²) noise on the pixel coordinates in both images: (A1ᵀA1 + A2ᵀA2)/σ², A_k the
    Jacobian of camera k's projection at the point (depth is the weak direction)."""
    out = np.empty((len(X_L), 3, 3))
    for n, X in enumerate(np.asarray(X_L, dtype=float)):
        info = np.zeros((3, 3))
        for K, M, q in ((rig.K1, np.eye(3), X), (rig.K2, rig.R, rig.R @ X + rig.T)):
            h = K @ q
            A = np.array([[1.0 / h[2], 0.0, -h[0] / (h[2] * h[2])],
                          [0.0, 1.0 / h[2], -h[1] / (h[2] * h[2])]]) @ K @ M
            info += A.T @ A
        out[n] = info / (sigma_px * sigma_px)
    return out


def locate_from_points(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    calib: StereoCalibration,
    target: TargetGeometry,
    inlier_threshold_px: float | None = None,
    attitude_prior: np.ndarray | None = None,
    *,
    vertex_noise_px: float | None = None,
    attitude_prior_std_rad: float = 0.0,
    min_inliers: int = MIN_INLIERS,
    six_dof: bool = True,
) -> StereoFix | None:
    """The aircraft's pose from the 8 target vertices seen in both images (sections II–III).

    Args:
        uv_left, uv_right: (8, 2) detected vertices in pixels (distorted image coordinates), in
            the vertex order of protocol/target.py; a row of NaN marks a vertex not detected.
        calib: the stereo calibration (K, D, R, T and, for the aircraft pose, the mount).
        target: the target's geometry and placement.
        inlier_threshold_px: Sampson distance (px, see epipolar.sampson_distance) from which
            a correspondence is rejected. Default: the chi-square rule for `vertex_noise_px`
            (module notes).
        attitude_prior: optional R_world_body (3×3) known from elsewhere (the IMU's attitude in
            the ATTITUDE telemetry). If given, position_m and points_m use this rotation and
            only the translation comes from vision (pose.position_with_known_attitude) — far
            better conditioned laterally than the 6-DoF fit; R_world_body and yaw_rad of the
            fix remain the vision's own 6-DoF estimate.
        attitude_prior_std_rad: 0 (default): the prior is taken as exact
            (pose.position_with_known_attitude). > 0: its σ (rad, per axis); the rotation is
            then fitted too, weighted against the prior (pose.pose_with_attitude_prior) —
            what an in-flight IMU attitude, wrong by degrees while the aircraft accelerates,
            needs (the station's `vision.attitude_prior_std_deg`).
        vertex_noise_px: σ (px) of the noise on each detected vertex coordinate, for the inlier
            threshold τ = 3.29 σ (`inlier_threshold_for_noise`); default
            DEFAULT_VERTEX_NOISE_PX. Not together with `inlier_threshold_px`.

        min_inliers: fewer surviving vertices is "not found" (default `MIN_INLIERS` = 6, for
            the 6-DoF fit; the gravity centre's pipeline asks `MIN_INLIERS_CENTRE`).
        six_dof: False — only the gravity centre is wanted: the rigid fit of the target (the
            6-DoF fields) is skipped whenever a complete opposite pair gives the centre.

    Returns:
        A StereoFix, or None when fewer than `min_inliers` vertices survive (not found).
    """
    threshold = resolve_inlier_threshold(inlier_threshold_px, vertex_noise_px)
    uv_left = _check_points(uv_left, "uv_left")
    uv_right = _check_points(uv_right, "uv_right")
    return _locate(uv_left, uv_right, _rig_for(calib), target, threshold, attitude_prior,
                   prior_std_rad=attitude_prior_std_rad, min_inliers=min_inliers,
                   six_dof=six_dof)


def position_std_first_order(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    calib: StereoCalibration,
    target: TargetGeometry,
    sigma_px: float,
    inlier_threshold_px: float | None = None,
    step_px: float = 1e-3,
    attitude_prior: np.ndarray | None = None,
    *,
    vertex_noise_px: float | None = None,
    quantity: str = "position",
) -> np.ndarray:
    """First-order standard deviation (3,) of the fix position under pixel noise σ.

    `quantity`: "position" — the 6-DoF (or prior) fix of the body origin in the scenario
    frame; "target_body" — the target's gravity centre in the body frame (the paper's
    measurement, `StereoFix.target_body_m`, per body axis).

    Every coordinate of every vertex in both images is taken as perturbed by independent
    N(0, σ²) noise. The Jacobian J (3 × 32) of the whole `locate_from_points` mapping
    (undistortion, correction, triangulation, rigid fit, mount) is computed by central
    differences of `step_px`, holding the inlier set of the unperturbed fix fixed; then
    Σ = σ² J Jᵀ and the result is sqrt(diag Σ), per scenario axis, in metres. `attitude_prior`
    as in locate_from_points (held fixed: the prior's own error is not included); the inlier
    threshold of the unperturbed fix as in locate_from_points.

    Raises ValueError if the unperturbed points give no fix.
    """
    if quantity not in ("position", "target_body"):
        raise ValueError(f"quantity must be 'position' or 'target_body', not {quantity!r}")
    threshold = resolve_inlier_threshold(inlier_threshold_px, vertex_noise_px)
    uv_left = _check_points(uv_left, "uv_left")
    uv_right = _check_points(uv_right, "uv_right")
    rig = _rig_for(calib)

    def value(fix: StereoFix) -> np.ndarray:
        return fix.position_m if quantity == "position" else fix.target_body_m

    nominal = _locate(uv_left, uv_right, rig, target, threshold, attitude_prior)
    if nominal is None:
        raise ValueError("no stereo fix at the given points: the bound is undefined")
    mask = nominal.inlier_mask
    uv = np.concatenate([uv_left, uv_right], axis=0)  # (16, 2)
    used = np.concatenate([mask, mask])
    cols = []
    for i in np.flatnonzero(used):
        for j in range(2):
            plus = uv.copy()
            minus = uv.copy()
            plus[i, j] += step_px
            minus[i, j] -= step_px
            fp = _locate(plus[:8], plus[8:], rig, target, threshold, attitude_prior, mask)
            fm = _locate(minus[:8], minus[8:], rig, target, threshold, attitude_prior, mask)
            if fp is None or fm is None:
                raise ValueError("fix lost under a perturbation of step_px; reduce step_px")
            cols.append((value(fp) - value(fm)) / (2.0 * step_px))
    J = np.column_stack(cols)  # (3, 2·2·inliers); unused vertices contribute nothing
    return float(sigma_px) * np.sqrt(np.sum(J * J, axis=1))
