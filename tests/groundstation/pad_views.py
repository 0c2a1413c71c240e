"""Shared helpers of the landing-pad tests: poses over the pad and an independent pinhole.

The pinhole here is written out from the documented camera (640×480, 60° horizontal field of
view, principal point at the centre, seed 002's downward mount: image x = body right, image
y = body back, optical axis = body z) and the documented pad (protocol.landing_pad's
docstring) — it uses neither firmware_sim.vehicle.camera nor LandingPadGeometry, so a test
comparing the detector with it checks the renderer, the camera and the contract order too.
"""

from __future__ import annotations

import math

import numpy as np

from protocol.frames import euler_zyx_to_R

F_PX = 320.0 / math.tan(math.radians(30.0))
CX, CY = 319.5, 239.5
K = np.array([[F_PX, 0.0, CX], [0.0, F_PX, CY], [0.0, 0.0, 1.0]])
# columns: the camera's x, y, z axes in body FRD coordinates
R_BODY_CAM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def documented_pad_points() -> np.ndarray:
    """The default pad's 20 features (pad frame = world NED, z = 0), written from the docs.

    Border: ±0.30 m square; H: bars along x, x ∈ ±0.18, y ∈ ±[0.06, 0.14], crossbar
    x ∈ ±0.04; marker: 0.08 m square at (0.10, 0.22). Clockwise from above (x ahead, y right),
    each from its front-left corner; the H from its left bar's front end.
    """
    border = [(0.30, -0.30), (0.30, 0.30), (-0.30, 0.30), (-0.30, -0.30)]
    h = [(0.18, -0.14), (0.18, -0.06), (0.04, -0.06), (0.04, 0.06), (0.18, 0.06), (0.18, 0.14),
         (-0.18, 0.14), (-0.18, 0.06), (-0.04, 0.06), (-0.04, -0.06), (-0.18, -0.06),
         (-0.18, -0.14)]
    marker = [(0.14, 0.18), (0.14, 0.26), (0.06, 0.26), (0.06, 0.18)]
    return np.array([(x, y, 0.0) for x, y in border + h + marker])


def pinhole(R_world_body: np.ndarray, p_world_body: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Pixels of world points seen by the documented camera on the body at (R, p)."""
    R_wc = R_world_body @ R_BODY_CAM
    q = (pts - p_world_body) @ R_wc  # camera coordinates, row-wise Rᵀ(X − c)
    assert np.all(q[:, 2] > 0)
    return np.column_stack([F_PX * q[:, 0] / q[:, 2] + CX, F_PX * q[:, 1] / q[:, 2] + CY])


def pose_over_pad(height: float, yaw: float, tilt: float = 0.0, tilt_dir: float = 0.0,
                  offset: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Body (R, p) in NED at `height` whose optical axis meets the ground at `offset`.

    `tilt` (rad) about a horizontal body axis at angle `tilt_dir` from body x: the pad is then
    seen obliquely (at `tilt` from the optical axis' foot), still near the image centre.
    """
    R = euler_zyx_to_R(yaw, tilt * math.cos(tilt_dir), tilt * math.sin(tilt_dir))
    axis = R @ R_BODY_CAM[:, 2]
    p = -axis * (height / axis[2])
    p[:2] += offset
    return R, p


def in_view(px: np.ndarray, margin: float = 4.0) -> bool:
    """True when every point is inside the 640×480 image with `margin` px to spare."""
    return bool(np.all(px[:, 0] > margin) and np.all(px[:, 0] < 639 - margin)
                and np.all(px[:, 1] > margin) and np.all(px[:, 1] < 479 - margin))
