"""From reconstructed vertices to where the target is, and to the aircraft's pose.

The paper's method (section III, and the abstract's split of the work: "stereo vision for the
3-D position, the IMU for the orientation"): the correlated points are the rectangles'
vertices and their **gravity centre**; the centre's 3-D position relative to the cameras is
what stereo measures well (≈ 1–3 mm per px laterally, a few cm per px in depth at 1.4 m), and
the aircraft's orientation comes from its IMU. `target_centre_from_points` and
`target_in_body` give that measurement; the rotation into the scenario frame needs the
attitude *at the exposure* and happens on board (MCU2, `firmware_sim/mcu2/target_fix.py`).

The 3-D vertices come out of triangulation (section III) in the left camera frame L. The
target's geometry and placement are known (protocol/target.py): fitting the target-frame
vertices to the reconstruction gives the target's pose in L, hence L's pose in the scenario
frame, and with the camera mount (X_B = R_BL·X_L + T_BL) the aircraft's pose: position ξ and
the rotation R of eq. (24), from which yaw ψ is read (Z–Y–X Euler angles).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from protocol.frames import R_to_euler_zyx
from protocol.target import TargetGeometry

# The 8 vertices (protocol/target.py order: outer TL, TR, BR, BL, inner TL, TR, BR, BL) form
# four pairs symmetric about the common gravity centre: the midpoint of each is the centre.
CENTRE_PAIRS = ((0, 2), (1, 3), (4, 6), (5, 7))


def target_centre_from_points(points: np.ndarray, mask: np.ndarray | None = None
                              ) -> tuple[np.ndarray, int] | None:
    """The target's gravity centre (3,) from its reconstructed vertices, and the pairs used.

    The mean of the midpoints of the opposite-vertex pairs (`CENTRE_PAIRS`) whose two ends
    are both selected by `mask`: the centre for any such subset (each midpoint is the centre),
    so a dropped outlier moves nothing but the noise. With all 8 vertices it is their
    centroid. None when no complete pair is left.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    sel = np.ones(len(P), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    mids = [0.5 * (P[i] + P[j]) for i, j in CENTRE_PAIRS if sel[i] and sel[j]]
    if not mids:
        return None
    return np.mean(mids, axis=0), len(mids)


def target_in_body(centre_left_cam: np.ndarray, R_BL: np.ndarray | None,
                   T_BL: np.ndarray | None) -> np.ndarray:
    """The target centre in the body frame, X_B = R_BL·X_L + T_BL (the left camera frame
    itself when the calibration has no mount)."""
    c = np.asarray(centre_left_cam, dtype=float).reshape(3)
    if R_BL is None or T_BL is None:
        return c
    return np.asarray(R_BL, dtype=float) @ c + np.asarray(T_BL, dtype=float).reshape(3)


def fit_rigid(points_a: np.ndarray, points_b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares rigid transform b ≈ R a + t (Kabsch/Umeyama without scale).

    Args:
        points_a, points_b: (N, 3) corresponding points, N ≥ 3 and not collinear.

    Returns:
        (R, t, rms): a proper rotation (det R = +1; a reflection is never returned), the
        translation (3,), and the RMS residual ‖b − (R a + t)‖ over the points (same unit).
    """
    a = np.asarray(points_a, dtype=float).reshape(-1, 3)
    b = np.asarray(points_b, dtype=float).reshape(-1, 3)
    n = a.shape[0]
    if a.shape != b.shape or n < 3:
        raise ValueError("fit_rigid needs two (N, 3) arrays of the same shape with N >= 3")
    ca = a.sum(axis=0) / n
    cb = b.sum(axis=0) / n
    H = (a - ca).T @ (b - cb)  # cross-covariance Σ (a − ā)(b − b̄)ᵀ
    U, _, Vt = np.linalg.svd(H)
    R = Vt.T @ U.T
    if _det3(R) < 0:  # a reflection: flip the axis of the least singular value
        R = Vt.T @ np.diag([1.0, 1.0, -1.0]) @ U.T
    t = cb - R @ ca
    r = b - (a @ R.T + t)
    rms = float(np.sqrt((r * r).sum() / n))
    return R, t, rms


def _det3(M: np.ndarray) -> float:
    """Determinant of a 3×3 matrix (cheaper than np.linalg.det for one small matrix)."""
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


@lru_cache(maxsize=16)
def _target_constants(target: TargetGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices in T, R_world_target, centre) of a (frozen, hashable) target, computed once."""
    out = (target.vertices_target(), target.R_world_target(), np.asarray(target.centre_m, float))
    for a in out:
        a.setflags(write=False)
    return out


def camera_pose_from_points(
    points_left_cam: np.ndarray,
    target: TargetGeometry,
    mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Left camera centre (3,) and rotation R_world_L (3×3) in the scenario frame, and fit RMS.

    Fits p_L = R_ct p_T + t_ct to the target's vertices (only those selected by `mask`, if given,
    at least 3). With p_world = R_wt p_T + c_t (the target's placement):
    R_world_L = R_wt R_ctᵀ and the camera centre C_L = c_t − R_world_L t_ct.
    """
    P = np.asarray(points_left_cam, dtype=float).reshape(-1, 3)
    V, R_wt, c_t = _target_constants(target)
    if P.shape != V.shape:
        raise ValueError(f"points_left_cam must have shape {V.shape}, got {P.shape}")
    sel = np.ones(len(V), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    R_ct, t_ct, rms = fit_rigid(V[sel], P[sel])
    R_wL = R_wt @ R_ct.T
    C_L = c_t - R_wL @ t_ct
    return C_L, R_wL, rms


def aircraft_pose_from_points(
    points_left_cam: np.ndarray,
    target: TargetGeometry,
    R_BL: np.ndarray | None,
    T_BL: np.ndarray | None,
    mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Aircraft position (3,), R_world_body (3×3, eq. 24) and yaw ψ (rad) from the 8 vertices.

    Args:
        points_left_cam: (8, 3) reconstructed vertices in the left camera frame, in the vertex
            order of protocol/target.py.
        target: the target's geometry and placement in the scenario frame.
        R_BL, T_BL: the left camera's mount, X_B = R_BL·X_L + T_BL. If either is None the left
            camera's own pose is returned (its centre, R_world_L and the ψ of that matrix).
        mask: optional (8,) booleans selecting the vertices to fit (the stereo inliers).

    Returns:
        (position_world, R_world_body, yaw_rad). With R_world_B = R_world_L R_BLᵀ, the body
        origin is C_L − R_world_B T_BL; ψ from protocol.frames.R_to_euler_zyx.
    """
    C_L, R_wL, _ = camera_pose_from_points(points_left_cam, target, mask)
    return body_pose_from_camera_pose(C_L, R_wL, R_BL, T_BL)


def position_with_known_attitude(
    points_left_cam: np.ndarray,
    target: TargetGeometry,
    R_world_body: np.ndarray,
    R_BL: np.ndarray | None,
    T_BL: np.ndarray | None,
    mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body position from the vertices' centroid when the attitude is known (e.g. from the IMU).

    The 6-DoF fit is ill-conditioned for a small planar target seen from afar: tilting the
    camera by δ about the target and sliding it sideways by ~distance·δ changes the images very
    little, so stereo depth noise on the vertices becomes a large lateral position error (see
    the tests: ~0.1 m at σ = 0.5 px at the hover point). With the rotation taken from a prior
    (R_world_L = R_world_body R_BL), only the translation is estimated — from the centroid p̄_L
    of the reconstructed vertices and the centroid w̄ of the same vertices on the board:
    C_L = w̄ − R_world_L p̄_L, body origin = C_L − R_world_body T_BL.

    Returns (position_world, C_L, R_world_L). Without a mount (None), `R_world_body` is taken as
    the left camera's own rotation and C_L is returned as the position.
    """
    P = np.asarray(points_left_cam, dtype=float).reshape(-1, 3)
    V, R_wt, c_t = _target_constants(target)
    if P.shape != V.shape:
        raise ValueError(f"points_left_cam must have shape {V.shape}, got {P.shape}")
    sel = np.ones(len(V), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    k = int(sel.sum())
    if k < 1:
        raise ValueError("no vertex selected")
    R_wB = np.asarray(R_world_body, dtype=float)
    w_bar = R_wt @ (V[sel].sum(axis=0) / k) + c_t
    p_bar = P[sel].sum(axis=0) / k
    if R_BL is None or T_BL is None:
        C_L = w_bar - R_wB @ p_bar
        return C_L, C_L, R_wB
    R_wL = R_wB @ np.asarray(R_BL, dtype=float)
    C_L = w_bar - R_wL @ p_bar
    return C_L - R_wB @ np.asarray(T_BL, dtype=float).reshape(3), C_L, R_wL


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation exp([w]×) (Rodrigues)."""
    th = float(np.sqrt(w @ w))
    K = _skew(w)
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + (np.sin(th) / th) * K + ((1.0 - np.cos(th)) / (th * th)) * (K @ K)


def _so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector w with exp([w]×) = R (angles below π)."""
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0)))
    th = float(np.arccos(c))
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v if th < 1e-9 else v * (th / np.sin(th))


def pose_with_attitude_prior(
    points_left_cam: np.ndarray,
    target: TargetGeometry,
    R_world_body_prior: np.ndarray,
    R_BL: np.ndarray,
    T_BL: np.ndarray,
    mask: np.ndarray,
    point_information: np.ndarray,
    prior_std_rad: float,
    iterations: int = 4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body position with the attitude taken as a *prior* of finite confidence.

    `position_with_known_attitude` trusts the prior exactly. MCU1's attitude is not that good:
    its accelerometer feels the lateral rotors' thrust and any acceleration as tilt (1–2° in a
    transient), and its tilt-compensated magnetometer turns a tilt error into a larger yaw error
    (×1.6 at the scenario's 58° field inclination); at 1.4 m each degree of yaw or roll is a
    2.4 cm error in x or z, and in closed loop the error grows. Here the rotation R_ct and
    translation t_ct of p_L = R_ct v + t_ct minimise (Gauss–Newton, from the prior)

        Σ_i (p_i − R_ct v_i − t_ct)ᵀ W_i (p_i − R_ct v_i − t_ct) + |log(R_ct R_priorᵀ)|² / σ_R²,

    W_i the information (3×3) of reconstructed vertex i (from the stereo geometry and the
    vertex noise), σ_R = `prior_std_rad`: where the vertices pin the rotation down (the roll
    about the line of sight, any axis at low pixel noise) vision wins; where they do not (the
    tilt ↔ sideways-slide ambiguity at high noise) the prior does.

    Returns (position_world, C_L, R_world_L), as position_with_known_attitude.
    """
    if not prior_std_rad > 0:
        raise ValueError(f"prior_std_rad must be > 0, got {prior_std_rad!r}")
    P = np.asarray(points_left_cam, dtype=float).reshape(-1, 3)
    V, R_wt, c_t = _target_constants(target)
    sel = np.asarray(mask, dtype=bool)
    Pv, Vv = P[sel], V[sel]
    W = np.asarray(point_information, dtype=float).reshape(-1, 3, 3)
    if len(W) == len(P):
        W = W[sel]
    if len(Pv) < 3 or len(W) != len(Pv):
        raise ValueError("pose_with_attitude_prior needs ≥ 3 selected vertices and one "
                         "information matrix per vertex")
    R_BL = np.asarray(R_BL, dtype=float)
    R_prior = (np.asarray(R_world_body_prior, dtype=float) @ R_BL).T @ R_wt  # R_ct of the prior
    R_ct = R_prior
    t_ct = (Pv - Vv @ R_ct.T).mean(axis=0)
    W_prior = np.eye(3) / (prior_std_rad * prior_std_rad)
    for _ in range(iterations):
        # r_i(δ) ≈ r_i + J_i δ with J_i = [[R v_i]×, −I] for R ← exp([δω]×) R, t ← t + δt.
        RV = Vv @ R_ct.T
        r = Pv - RV - t_ct
        H = np.zeros((6, 6))
        g = np.zeros(6)
        for rv, ri, Wi in zip(RV, r, W, strict=True):
            J = np.hstack([_skew(rv), -np.eye(3)])
            JW = J.T @ Wi
            H += JW @ J
            g -= JW @ ri
        w0 = _so3_log(R_ct @ R_prior.T)
        H[:3, :3] += W_prior
        g[:3] -= W_prior @ w0
        d = np.linalg.solve(H, g)
        R_ct = _so3_exp(d[:3]) @ R_ct
        t_ct = t_ct + d[3:]
    R_wL = R_wt @ R_ct.T
    C_L = c_t - R_wL @ t_ct
    R_wB = R_wL @ R_BL.T
    return C_L - R_wB @ np.asarray(T_BL, dtype=float).reshape(3), C_L, R_wL


def body_pose_from_camera_pose(
    C_L: np.ndarray, R_wL: np.ndarray, R_BL: np.ndarray | None, T_BL: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, float]:
    """(position, R_world_body, ψ) of the body from the left camera's pose and its mount.

    X_B = R_BL·X_L + T_BL ⇒ R_world_B = R_world_L R_BLᵀ and the body origin is
    C_L − R_world_B T_BL. Without a mount (None), the camera's own pose is returned.
    """
    if R_BL is None or T_BL is None:
        return C_L, R_wL, R_to_euler_zyx(R_wL)[0]
    R_wB = R_wL @ np.asarray(R_BL, dtype=float).T
    position = C_L - R_wB @ np.asarray(T_BL, dtype=float).reshape(3)
    return position, R_wB, R_to_euler_zyx(R_wB)[0]
