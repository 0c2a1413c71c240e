"""Four coplanar ground landmarks seen by one downward camera (seed 001): the rendering hook.

The paper gives neither the landmarks nor the camera. Choices (docs/seed001_ibvs.md):
- Landmarks: a 0.6 m × 0.4 m rectangle on the ground (world z = 0), centred on the origin
  ("four feature points distributed around the origin"). A rectangle, not a square, so that
  the image orientation α (28) is defined (μ20 ≠ μ02).
- Intrinsics: f = 133.3 px from the paper's "2 pixels ≈ 7.5 mm in the horizontal plane 0.5 m
  above the target" (f = 2 px · 0.5 m / 7.5 mm), 320 × 240 pixels, principal point at the
  image centre, no distortion; the camera at the centre of mass, looking down along −body z
  (cR_r = diag(1, −1, −1) of (17)).

`project_landmarks` is the pure projection (pinhole, OpenCV's lens model through
`PinholeCamera.project`); `noisy_landmark_points` is the named option "projected points plus
Gaussian pixel noise" that stands in for detecting the landmarks in a rendered image.
`normalised_points` is the on-board side: pixels back to the normalised coordinates the
image moments (firmware_sim.control.image_moments) are computed from.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from firmware_sim.control.image_moments import DOWNWARD_CAMERA_R_CB
from firmware_sim.vehicle.camera import PinholeCamera

Array = np.ndarray

#: f in pixels from "2 px ≈ 7.5 mm at 0.5 m" (seed 001, §6).
PAPER_FOCAL_PX = 2.0 * 0.5 / 7.5e-3

DEFAULT_LANDMARKS_W = (
    (0.30, 0.20, 0.0),
    (-0.30, 0.20, 0.0),
    (-0.30, -0.20, 0.0),
    (0.30, -0.20, 0.0),
)


@dataclass(frozen=True)
class DownwardCameraSpec:
    """Intrinsics (px), size and mount of the downward camera; `camera()` builds it.

    cx, cy default to the image centre in OpenCV's pixel-centre convention ((w − 1)/2,
    (h − 1)/2). t_BC is the optical centre in the body frame (ʳt_c of (17)).
    """

    width: int = 320
    height: int = 240
    fx: float = PAPER_FOCAL_PX
    fy: float = PAPER_FOCAL_PX
    cx: float | None = None
    cy: float | None = None
    t_BC: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError("width and height must be > 0")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError("fx and fy must be > 0")

    def camera(self) -> PinholeCamera:
        """The PinholeCamera (no distortion) with R_BC = cR_rᵀ = diag(1, −1, −1)."""
        cx = (self.width - 1) / 2 if self.cx is None else self.cx
        cy = (self.height - 1) / 2 if self.cy is None else self.cy
        return PinholeCamera(width=self.width, height=self.height, fx=self.fx, fy=self.fy,
                             cx=cx, cy=cy, R_BC=DOWNWARD_CAMERA_R_CB.T, t_BC=self.t_BC)


def landmarks_array(points_w: Array = DEFAULT_LANDMARKS_W) -> Array:
    """The landmarks as an (n, 3) array, checked coplanar on the ground (z = 0)."""
    P = np.asarray(points_w, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 3:
        raise ValueError(f"landmarks must have shape (n, 3) with n ≥ 3, got {P.shape}")
    if not np.all(np.isfinite(P)) or np.any(np.abs(P[:, 2]) > 1e-12):
        raise ValueError("landmarks must be finite points on the ground plane z = 0")
    return P


@dataclass(frozen=True)
class LandmarkView:
    """Pixel coordinates (n, 2) of the landmarks and which of them the camera sees."""

    uv: Array
    visible: Array  # bool (n,): in front of the camera and inside the image

    @property
    def all_visible(self) -> bool:
        """True when every landmark is in the image (the moments need all of them)."""
        return bool(np.all(self.visible))


def project_landmarks(camera: PinholeCamera, landmarks_w: Array, R_WB: Array,
                      p_WB: Array) -> LandmarkView:
    """Project the world landmarks into the camera for the body pose (R_WB, p_WB)."""
    uv = camera.project(landmarks_array(landmarks_w), R_WB, p_WB)
    finite = np.all(np.isfinite(uv), axis=1)
    u, v = np.where(finite, uv[:, 0], -1.0), np.where(finite, uv[:, 1], -1.0)
    inside = finite & (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) \
        & (v <= camera.height - 0.5)
    return LandmarkView(uv=uv, visible=inside)


def noisy_landmark_points(camera: PinholeCamera, landmarks_w: Array, R_WB: Array,
                          p_WB: Array, sigma_px: float, rng: np.random.Generator
                          ) -> LandmarkView:
    """The named option "projected points + noise": i.i.d. N(0, σ²) px on u and v.

    A point pushed out of the image by the noise counts as not visible. `rng` comes from the
    session's seed (child_rng), so runs repeat bit for bit.
    """
    if sigma_px < 0:
        raise ValueError("sigma_px must be ≥ 0")
    view = project_landmarks(camera, landmarks_w, R_WB, p_WB)
    noise = rng.normal(0.0, sigma_px, size=view.uv.shape) if sigma_px > 0 else 0.0
    uv = view.uv + noise
    inside = view.visible & (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5) \
        & (uv[:, 1] >= -0.5) & (uv[:, 1] <= camera.height - 0.5)
    return LandmarkView(uv=uv, visible=inside)


def normalised_points(camera: PinholeCamera, uv: Array) -> Array:
    """Pixels (n, 2) → normalised image coordinates (x, y) = (X/Z, Y/Z) of the camera frame.

    Lens distortion, if the camera has any, is removed with OpenCV's undistortPoints.
    """
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    if camera.has_distortion:
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        return cv2.undistortPoints(uv.reshape(-1, 1, 2), camera.K, camera.dist,
                                   criteria=crit).reshape(-1, 2)
    return (uv - (camera.cx, camera.cy)) / (camera.fx, camera.fy)
