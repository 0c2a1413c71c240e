"""Synthetic stereo rigs for the vision tests — plain numpy, no firmware_sim.

Scenario conventions (the simulator's): board in the plane y = 0 facing +y, centre (0, 0, 0.60);
aircraft hovering at (0, 1.40, 0.60) with zero attitude; cameras look along body −y with
x_c = −x_B, y_c = −z_B, z_c = −y_B (R_BL below); left camera at body (0.06, −0.05, 0), right at
(−0.06, −0.05, 0), same orientation, so R = I and T = (−0.12, 0, 0) in OpenCV's convention.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from groundstation.vision.calibration import StereoCalibration
from protocol.frames import euler_zyx_to_R

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
R_BL = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
T_BL = np.array([0.06, -0.05, 0.0])
T_BR = np.array([-0.06, -0.05, 0.0])
HOVER = np.array([0.0, 1.40, 0.60])


def skew(t: np.ndarray) -> np.ndarray:
    return np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]], dtype=float)


def project(K_: np.ndarray, R: np.ndarray, t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pixels of X (N, 3) in a camera with X_c = R X + t (no distortion)."""
    h = (X @ R.T + t) @ K_.T
    return h[:, :2] / h[:, 2:3]


def true_F(K1: np.ndarray, K2: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    F = np.linalg.inv(K2).T @ skew(T) @ R @ np.linalg.inv(K1)
    return F / np.linalg.norm(F)


def same_up_to_scale(A: np.ndarray, B: np.ndarray) -> float:
    """Distance between two matrices after unit-norm scaling, minimised over the sign."""
    a = A / np.linalg.norm(A)
    b = B / np.linalg.norm(B)
    return float(min(np.abs(a - b).max(), np.abs(a + b).max()))


@dataclass
class GeneralRig:
    """A stereo pair with a slight rotation, so that the epipoles are finite."""

    R: np.ndarray
    T: np.ndarray

    @property
    def F(self) -> np.ndarray:
        return true_F(K, K, self.R, self.T)

    def views(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return project(K, np.eye(3), np.zeros(3), X), project(K, self.R, self.T, X)


@pytest.fixture
def general_rig() -> GeneralRig:
    R = cv2.Rodrigues(np.array([0.03, -0.06, 0.02]))[0]
    return GeneralRig(R=R, T=np.array([-0.12, 0.01, 0.004]))


def cloud(rng: np.random.Generator, n: int) -> np.ndarray:
    """Non-planar points 1.0–1.8 m in front of the left camera, inside the image."""
    z = rng.uniform(1.0, 1.8, n)
    x = rng.uniform(-0.4, 0.4, n) * z
    y = rng.uniform(-0.3, 0.3, n) * z
    return np.column_stack([x, y, z])


@dataclass
class Scenario:
    """The default experiment: calibration with the mount, and a camera model of the aircraft."""

    calib: StereoCalibration

    @staticmethod
    def camera_poses(position: np.ndarray, R_wB: np.ndarray):
        """World → camera (R, t) for the left and right cameras at the given aircraft pose."""
        R_wL = R_wB @ R_BL
        C_L = position + R_wB @ T_BL
        C_R = position + R_wB @ T_BR
        R_Lw = R_wL.T
        return (R_Lw, -R_Lw @ C_L), (R_Lw, -R_Lw @ C_R)

    def views(
        self,
        X_world: np.ndarray,
        position: np.ndarray,
        R_wB: np.ndarray,
        D: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        (Rl, tl), (Rr, tr) = self.camera_poses(position, R_wB)
        if D is None:
            return project(K, Rl, tl, X_world), project(K, Rr, tr, X_world)
        out = []
        for R, t in ((Rl, tl), (Rr, tr)):
            uv, _ = cv2.projectPoints(X_world, cv2.Rodrigues(R)[0], t, K, D)
            out.append(uv.reshape(-1, 2))
        return out[0], out[1]

    def left_camera_points(self, X_world: np.ndarray, position: np.ndarray, R_wB: np.ndarray):
        (Rl, tl), _ = self.camera_poses(position, R_wB)
        return X_world @ Rl.T + tl


def make_calibration(D: np.ndarray | None = None, mount: bool = True) -> StereoCalibration:
    D = np.zeros(5) if D is None else np.asarray(D, dtype=float)
    return StereoCalibration(
        K1=K.copy(),
        D1=D.copy(),
        K2=K.copy(),
        D2=D.copy(),
        R=np.eye(3),
        T=np.array([-0.12, 0.0, 0.0]),
        image_size=(320, 240),
        R_BL=R_BL.copy() if mount else None,
        T_BL=T_BL.copy() if mount else None,
    )


@pytest.fixture
def scenario() -> Scenario:
    return Scenario(calib=make_calibration())


def attitude(psi: float, theta: float, phi: float) -> np.ndarray:
    return euler_zyx_to_R(psi, theta, phi)


@pytest.fixture
def synth() -> SimpleNamespace:
    """The helpers above, for tests (conftest modules are not imported by name)."""
    return SimpleNamespace(
        K=K,
        R_BL=R_BL,
        T_BL=T_BL,
        T_BR=T_BR,
        HOVER=HOVER,
        skew=skew,
        project=project,
        true_F=true_F,
        same_up_to_scale=same_up_to_scale,
        cloud=cloud,
        make_calibration=make_calibration,
        attitude=attitude,
        Scenario=Scenario,
    )
