"""A pinhole camera with OpenCV's lens model, mounted on the aircraft body.

The camera frame is OpenCV's (x right in the image, y down, z along the optical axis). The
mount is given in the body frame: X_B = R_BC·X_C + t_BC, so R_BC's columns are the camera axes
expressed in body coordinates and t_BC is the optical centre in the body frame. Poses of the
body come from the plant in the paper's frame: X_W = R_world_body·X_B + p_world_body (eq. 24).

Pixel convention (OpenCV's): integer pixel coordinates are pixel *centres*; pixel (i, j)
covers [i − ½, i + ½] × [j − ½, j + ½].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

Array = np.ndarray


def _frozen_array(value: object, shape: tuple[int, ...], name: str) -> Array:
    """A read-only float64 copy of `value` with the given shape (ValueError naming `name`)."""
    arr = np.array(value, dtype=np.float64)
    if arr.size != int(np.prod(shape)):
        raise ValueError(f"{name} must have {int(np.prod(shape))} elements, shape {shape}")
    arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """Intrinsics (px), distortion (k1, k2, p1, p2, k3) and body mount of one camera.

    `eq=False`: cameras compare by identity, which keeps them hashable (the lens-distortion
    remap tables are cached per instance).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: Array = field(default_factory=lambda: np.zeros(5))
    R_BC: Array = field(default_factory=lambda: np.eye(3))
    t_BC: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError("camera width and height must be positive")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError("camera focal lengths fx, fy must be positive")
        object.__setattr__(self, "dist", _frozen_array(self.dist, (5,), "dist"))
        R = _frozen_array(self.R_BC, (3, 3), "R_BC")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError("R_BC must be a proper rotation matrix")
        object.__setattr__(self, "R_BC", R)
        object.__setattr__(self, "t_BC", _frozen_array(self.t_BC, (3,), "t_BC"))

    @property
    def K(self) -> Array:
        """The 3×3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        """True when any lens-distortion coefficient is non-zero."""
        return bool(np.any(self.dist != 0.0))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels, OpenCV's order."""
        return (self.width, self.height)

    def world_to_camera(self, R_world_body: Array, p_world_body: Array) -> tuple[Array, Array]:
        """(R_CW, t_CW) with X_C = R_CW·X_W + t_CW for the body pose given."""
        R_WB = np.asarray(R_world_body, dtype=float).reshape(3, 3)
        p_WB = np.asarray(p_world_body, dtype=float).reshape(3)
        R_WC = R_WB @ self.R_BC
        c_W = R_WB @ self.t_BC + p_WB  # optical centre in the world
        R_CW = R_WC.T
        return R_CW, -R_CW @ c_W

    def points_in_camera(
        self, points_world: Array, R_world_body: Array, p_world_body: Array
    ) -> Array:
        """World points (N, 3) expressed in the camera frame (N, 3)."""
        R_CW, t_CW = self.world_to_camera(R_world_body, p_world_body)
        return np.asarray(points_world, dtype=float).reshape(-1, 3) @ R_CW.T + t_CW

    def project(self, points_world: Array, R_world_body: Array, p_world_body: Array) -> Array:
        """Pixel coordinates (N, 2) of world points, lens distortion included.

        Uses cv2.projectPoints so the lens model is exactly OpenCV's (the one the ground
        station's calibration estimates). Points behind the camera come out as NaN.
        """
        Xc = self.points_in_camera(points_world, R_world_body, p_world_body)
        out = np.full((Xc.shape[0], 2), np.nan)
        front = Xc[:, 2] > 1e-9
        if np.any(front):
            uv, _ = cv2.projectPoints(
                Xc[front].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist
            )
            out[front] = uv.reshape(-1, 2)
        return out

    def project_ideal(self, points_camera: Array) -> Array:
        """Distortion-free pinhole projection of camera-frame points (N, 3) → (N, 2)."""
        X = np.asarray(points_camera, dtype=float).reshape(-1, 3)
        return X[:, :2] / X[:, 2:3] * (self.fx, self.fy) + (self.cx, self.cy)

    def ideal_to_distorted(self, uv_ideal: Array) -> Array:
        """Ideal (undistorted) pixel coordinates (N, 2) → distorted pixel coordinates."""
        uv = np.asarray(uv_ideal, dtype=float).reshape(-1, 2)
        if not self.has_distortion:
            return uv.copy()
        xn = np.column_stack(
            [(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy, np.ones(len(uv))]
        )
        out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K,
                                   self.dist)
        return out.reshape(-1, 2)

    @cached_property
    def distortion_maps(self) -> tuple[Array, Array]:
        """For every pixel of the real (distorted) image, where it lies in the ideal image.

        Returns (map_x, map_y) float32 (height, width) for cv2.remap: the renderer draws an ideal
        pinhole image and pulls each distorted pixel from it, so straight edges curve exactly
        as OpenCV's lens model says. Computed once per camera (iterative undistortion).
        """
        xs, ys = np.meshgrid(np.arange(self.width, dtype=np.float64),
                             np.arange(self.height, dtype=np.float64))
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
        und = cv2.undistortPoints(pts, self.K, self.dist, P=self.K, criteria=crit).reshape(-1, 2)
        map_x = und[:, 0].reshape(self.height, self.width).astype(np.float32)
        map_y = und[:, 1].reshape(self.height, self.width).astype(np.float32)
        return map_x, map_y
