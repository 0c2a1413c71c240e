"""Stereo calibration of a rig: intrinsics K1, D1, K2, D2 and extrinsics R, T.

The layout is the one `cv2.stereoCalibrate` users know: a point X_L in the left camera frame
is X_R = R·X_L + T in the right camera frame. Optionally the left camera's mounting on the
aircraft body (R_BL, T_BL: X_B = R_BL·X_L + T_BL), which the ground station needs to turn the
camera's pose into the aircraft's position. Shared by both sides: the simulator describes its
rig with it, the ground station reads it (file I/O: `groundstation.vision.calibration`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StereoCalibration:
    """Intrinsics, distortion and extrinsics of a stereo pair (OpenCV conventions)."""

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    image_size: tuple[int, int] = (320, 240)  # (width, height)
    R_BL: np.ndarray | None = None
    T_BL: np.ndarray | None = None

    def projection_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """P1 = K1[I|0], P2 = K2[R|T]: left camera frame as the reconstruction frame."""
        P1 = self.K1 @ np.hstack([np.eye(3), np.zeros((3, 1))])
        P2 = self.K2 @ np.hstack([self.R, np.asarray(self.T, dtype=float).reshape(3, 1)])
        return P1, P2

    def fundamental(self) -> np.ndarray:
        """F of the calibrated rig, x_R^T F x_L = 0: F = K2^-T [T]x R K1^-1 (cf. eq. 8)."""
        t = np.asarray(self.T, dtype=float).reshape(3)
        tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
        E = tx @ self.R
        F = np.linalg.inv(self.K2).T @ E @ np.linalg.inv(self.K1)
        return F / np.linalg.norm(F)
