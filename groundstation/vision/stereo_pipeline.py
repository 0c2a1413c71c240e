"""Per-frame stereo pipeline: matched target vertices in both images → one position fix.

The chain of sections II–III of the paper, for the 8 vertices of the target:

1. undistort the detected corners (if the calibration has distortion) to ideal pinhole pixels;
2. select inliers by their Sampson distance under the **calibrated** fundamental matrix
   F = K2⁻ᵀ [T]× R K1⁻¹ (eq. 8 read backwards) — not an F estimated from this frame: the
   target's vertices are coplanar, a degenerate configuration for the 7-/8-point estimators
   (see epipolar.py);
3. move each inlier pair onto a pair of corresponding epipolar lines with the Hartley–Sturm
   optimal correction (eqs. 9–17);
4. triangulate linearly (eqs. 18–19) with P1 = K1[I|0], P2 = K2[R|T];
5. fit the known target geometry to the reconstructed vertices and turn the left camera's pose
   into the aircraft's pose (pose.py).

On conditioning: the target is small (0.40 m) and 1.4 m away, so a 6-DoF fit cannot tell a
slight tilt of the camera from a sideways slide — depth noise on the vertices becomes a large
lateral position error (≈ 0.11 m in x and 0.14 m in z at σ = 0.5 px at the hover point, against
≈ 2 mm / 12 mm / 1 mm with the attitude known). Pass `attitude_prior` (e.g. the IMU attitude
from the ATTITUDE telemetry) to estimate the translation only; the paper's vision supplies the
x–y position while the IMU supplies the attitude.

Fewer than `MIN_INLIERS` usable vertices is a clean "not found" (None), never an exception:
the estimator downstream simply has no measurement for this frame.

`position_std_first_order` propagates i.i.d. pixel noise through the whole mapping (numeric
Jacobian), the bound a benchmark compares with the Monte-Carlo error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from groundstation.vision.calibration import StereoCalibration
from groundstation.vision.epipolar import sampson_distance
from groundstation.vision.optimal_triangulation import optimal_correction
from groundstation.vision.pose import (
    body_pose_from_camera_pose,
    camera_pose_from_points,
    position_with_known_attitude,
)
from groundstation.vision.triangulation import project, triangulate_linear
from protocol.target import TargetGeometry

MIN_INLIERS = 6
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


def _undistort(uv: np.ndarray, K: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Ideal pinhole pixel coordinates: cv2.undistortPoints with P = K (NaN rows stay NaN)."""
    und = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D, P=K, criteria=_UNDISTORT_CRITERIA)
    return und.reshape(-1, 2)


class _Rig:
    """Per-calibration constants (F, P1, P2, mount, distortion flag), computed once."""

    __slots__ = ("F", "P1", "P2", "R", "T", "K1", "D1", "K2", "D2", "R_BL", "T_BL", "distorted")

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


def _locate(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    rig: _Rig,
    target: TargetGeometry,
    inlier_threshold_px: float,
    attitude_prior: np.ndarray | None = None,
    fixed_mask: np.ndarray | None = None,
) -> StereoFix | None:
    """The pipeline body; `fixed_mask` bypasses inlier selection (for differentiation)."""
    if rig.distorted:
        xl = _undistort(uv_left, rig.K1, rig.D1)
        xr = _undistort(uv_right, rig.K2, rig.D2)
    else:
        xl, xr = uv_left, uv_right
    finite = np.isfinite((xl + xr).sum(axis=1))  # NaN/inf anywhere in a row → not detected
    all_finite = bool(finite.all())

    if all_finite:
        d = sampson_distance(rig.F, xl, xr)
    else:
        d = np.full(8, np.inf)
        if finite.any():
            d[finite] = sampson_distance(rig.F, xl[finite], xr[finite])
    if fixed_mask is None:
        mask = d < inlier_threshold_px  # inf (missing) and nan compare False
    else:
        mask = np.asarray(fixed_mask, dtype=bool) & finite
    n_in = int(mask.sum())
    if n_in < MIN_INLIERS:
        return None

    # Optimal correction (eqs. 9–17), then linear triangulation (eqs. 18–19), left-camera frame.
    x1c, x2c = optimal_correction(rig.F, xl[mask], xr[mask])
    X_L = triangulate_linear(rig.P1, rig.P2, x1c, x2c)

    # Cheirality: a vertex must lie in front of both cameras (NaN fails too).
    front = (X_L[:, 2] > 0) & (X_L @ rig.R[2] + rig.T[2] > 0)
    if not front.all():
        idx = np.flatnonzero(mask)
        mask = mask.copy()
        mask[idx[~front]] = False
        n_in = int(mask.sum())
        if n_in < MIN_INLIERS:
            return None
        X_L = X_L[front]

    pts_L = np.full((8, 3), np.nan)
    pts_L[mask] = X_L

    # Reprojection error against the measured (undistorted) corners, both images.
    r1 = project(rig.P1, X_L) - xl[mask]
    r2 = project(rig.P2, X_L) - xr[mask]
    reproj = math.sqrt(float((r1 * r1).sum() + (r2 * r2).sum()) / (2 * n_in))
    dm = d[mask]
    f_res = math.sqrt(float(dm @ dm) / n_in)

    C_L, R_wL, fit_rms = camera_pose_from_points(pts_L, target, mask)
    position, R_wB, yaw = body_pose_from_camera_pose(C_L, R_wL, rig.R_BL, rig.T_BL)
    if attitude_prior is not None:
        position, C_L, R_wL = position_with_known_attitude(
            pts_L, target, attitude_prior, rig.R_BL, rig.T_BL, mask
        )
    points_world = pts_L @ R_wL.T + C_L
    return StereoFix(
        position_m=position,
        yaw_rad=yaw,
        R_world_body=R_wB,
        points_m=points_world,
        inliers=n_in,
        reprojection_error_px=reproj,
        fundamental_residual_px=f_res,
        inlier_mask=mask,
        rigid_fit_rms_m=fit_rms,
    )


def locate_from_points(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    calib: StereoCalibration,
    target: TargetGeometry,
    inlier_threshold_px: float = 2.0,
    attitude_prior: np.ndarray | None = None,
) -> StereoFix | None:
    """The aircraft's pose from the 8 target vertices seen in both images (sections II–III).

    Args:
        uv_left, uv_right: (8, 2) detected vertices in pixels (distorted image coordinates), in
            the vertex order of protocol/target.py; a row of NaN marks a vertex not detected.
        calib: the stereo calibration (K, D, R, T and, for the aircraft pose, the mount).
        target: the target's geometry and placement.
        inlier_threshold_px: Sampson distance (px, see epipolar.sampson_distance) above which a
            correspondence is rejected.
        attitude_prior: optional R_world_body (3×3) known from elsewhere (the IMU's attitude in
            the ATTITUDE telemetry). If given, position_m and points_m use this rotation and
            only the translation comes from vision (pose.position_with_known_attitude) — far
            better conditioned laterally than the 6-DoF fit; R_world_body and yaw_rad of the
            fix remain the vision's own 6-DoF estimate.

    Returns:
        A StereoFix, or None when fewer than 6 vertices survive (not found).
    """
    uv_left = _check_points(uv_left, "uv_left")
    uv_right = _check_points(uv_right, "uv_right")
    return _locate(uv_left, uv_right, _rig_for(calib), target, inlier_threshold_px, attitude_prior)


def position_std_first_order(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    calib: StereoCalibration,
    target: TargetGeometry,
    sigma_px: float,
    inlier_threshold_px: float = 2.0,
    step_px: float = 1e-3,
    attitude_prior: np.ndarray | None = None,
) -> np.ndarray:
    """First-order standard deviation (3,) of the fix position under pixel noise σ.

    Every coordinate of every vertex in both images is taken as perturbed by independent
    N(0, σ²) noise. The Jacobian J (3 × 32) of the whole `locate_from_points` mapping
    (undistortion, correction, triangulation, rigid fit, mount) is computed by central
    differences of `step_px`, holding the inlier set of the unperturbed fix fixed; then
    Σ = σ² J Jᵀ and the result is sqrt(diag Σ), per scenario axis, in metres. `attitude_prior`
    as in locate_from_points (held fixed: the prior's own error is not included).

    Raises ValueError if the unperturbed points give no fix.
    """
    uv_left = _check_points(uv_left, "uv_left")
    uv_right = _check_points(uv_right, "uv_right")
    rig = _rig_for(calib)
    nominal = _locate(uv_left, uv_right, rig, target, inlier_threshold_px, attitude_prior)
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
            fp = _locate(plus[:8], plus[8:], rig, target, inlier_threshold_px, attitude_prior, mask)
            fm = _locate(
                minus[:8], minus[8:], rig, target, inlier_threshold_px, attitude_prior, mask
            )
            if fp is None or fm is None:
                raise ValueError("fix lost under a perturbation of step_px; reduce step_px")
            cols.append((fp.position_m - fm.position_m) / (2.0 * step_px))
    J = np.column_stack(cols)  # (3, 2·2·inliers); unused vertices contribute nothing
    return float(sigma_px) * np.sqrt(np.sum(J * J, axis=1))
