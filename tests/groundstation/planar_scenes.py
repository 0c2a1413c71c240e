"""Synthetic planar scenes for the seed-003 estimator tests: plain numpy projection of known points.

Conventions (the seed's): a point's inertial coordinates q̃ and camera coordinates q satisfy
q̃ = R q + p (eq. 2.2); images are calibrated on the unit focal plane, x = q/q_z (eq. 2.5).
These helpers only project points; they never use the constraints under test (A, B).
"""

from __future__ import annotations

import math

import numpy as np

F_PX = 320.0 / math.tan(math.radians(30.0))  # 640 px across a 60° field of view: 554.3 px


def rot(w: np.ndarray) -> np.ndarray:
    """Rotation by ‖w‖ about w (Rodrigues), written out here independently of so3.exp_so3."""
    w = np.asarray(w, dtype=float)
    th = float(np.linalg.norm(w))
    if th == 0.0:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def project(Rc: np.ndarray, pc: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(m, 2) images of inertial points Q (m, 3) seen by a camera at (pc, Rc); asserts in front."""
    q = (Q - pc) @ Rc  # q = Rcᵀ(q̃ − pc), row-wise
    assert np.all(q[:, 2] > 0), "a point is behind the camera"
    return q[:, :2] / q[:, 2:3]


def h_pad_corners(size: float = 1.0) -> np.ndarray:
    """The 12 corners of an "H" of width/height `size` on the plane z = 0 (inertial), centred."""
    a, b, c = size / 2, size / 6, size / 10
    xy = [(-a, -a), (-b, -a), (-b, -c), (b, -c), (b, -a), (a, -a),
          (a, a), (b, a), (b, c), (-b, c), (-b, a), (-a, a)]
    return np.array([(x, y, 0.0) for x, y in xy])


def random_plane_scene(rng: np.random.Generator, m: int = 20):
    """Two camera frames viewing points on a tilted plane; returns the truth of eq. (3.1).

    Frame 0 is the inertial frame (R0 = I, p0 = 0). The plane has unit normal n0 (frame 0)
    at distance d0 in front of camera 0; camera 1 is at (p, R). Returns x0, x1, R, p, n, d with
    n = Rᵀn0 the normal in frame 1 and d camera 1's distance to the plane.
    """
    while True:
        n0 = np.array([rng.normal(0, 0.3), rng.normal(0, 0.3), 1.0])
        n0 /= np.linalg.norm(n0)
        d0 = rng.uniform(2.0, 8.0)
        R = rot(rng.normal(0, 0.25, 3))
        p = rng.normal(0, 0.3 * d0, 3)
        # points: rays of camera 0 within ±tan 30°, intersected with the plane n0ᵀq = d0
        xy = rng.uniform(-0.55, 0.55, (m, 2))
        rays = np.column_stack([xy, np.ones(m)])
        Q = rays * (d0 / (rays @ n0))[:, None]
        q1 = (Q - p) @ R
        d = float(d0 - n0 @ p)  # distance of camera 1: n0ᵀ(q̃ − p) = d for q̃ on the plane
        if d > 0.2 * d0 and np.all(q1[:, 2] > 0.1):
            break
    x0 = Q[:, :2] / Q[:, 2:3]
    x1 = q1[:, :2] / q1[:, 2:3]
    return x0, x1, R, p, R.T @ n0, d
