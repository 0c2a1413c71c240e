"""Image-moment features and interaction matrices of seed 001 against finite differences.

The truth here is independent of the code under test: landmarks are projected by a pinhole
written in this file, the camera (or body) is moved along each of the six unit twists by
scipy's rotation exponential, and the features' central differences give the interaction
matrix column by column. Every analytic form must agree to 1e-6 of the matrix's largest entry.
The printed forms the seed got wrong are checked to be wrong, so the deviations recorded in
docs/seed001_ibvs.md stay true.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.control.image_moments import (
    DOWNWARD_CAMERA_R_CB,
    alpha_rotational_terms,
    body_interaction_matrix,
    exact_moment_interaction_matrix,
    moment_features,
    moment_interaction_matrix,
    point_interaction_matrix,
    point_moments,
    wrap_alpha,
)

H = 1e-6  # finite-difference step (m, rad)
REL = 1e-6  # agreement asked by issue 15

RECTANGLE = np.array([[0.3, 0.2, 0], [-0.3, 0.2, 0], [-0.3, -0.2, 0], [0.3, -0.2, 0]])
QUAD = np.array([[0.32, 0.18, 0], [-0.21, 0.27, 0], [-0.26, -0.17, 0], [0.19, -0.24, 0]])
FIVE = np.array([[0.4, 0.1, 0], [0.05, 0.35, 0], [-0.3, 0.2, 0], [-0.2, -0.3, 0],
                 [0.25, -0.2, 0]])
LAYOUTS = {"rectangle": RECTANGLE, "quadrilateral": QUAD, "five": FIVE}

R_WC_LEVEL = DOWNWARD_CAMERA_R_CB.T  # camera looking down, x along world x, level body


def project(points_w: np.ndarray, R_WC: np.ndarray, c_w: np.ndarray):
    """Normalised image points and depths of world points (independent pinhole)."""
    Xc = (points_w - c_w) @ R_WC  # rows: R_WCᵀ (P − c)
    return Xc[:, :2] / Xc[:, 2:3], Xc[:, 2]


def camera_pose(yaw: float, tilt: tuple[float, float], c_w) -> tuple[np.ndarray, np.ndarray]:
    """A downward camera yawed and tilted (world-frame rotation vector) at centre c_w."""
    R_tilt = Rotation.from_rotvec([tilt[0], tilt[1], 0.0]).as_matrix()
    R_yaw = Rotation.from_rotvec([0.0, 0.0, yaw]).as_matrix()
    return R_tilt @ R_yaw @ R_WC_LEVEL, np.asarray(c_w, dtype=float)


def fd_matrix(f, n_out: int) -> np.ndarray:
    """Central differences of f(twist · t) at t = 0, one unit twist per column."""
    L = np.zeros((n_out, 6))
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = 1.0
        L[:, i] = (f(xi * H) - f(-xi * H)) / (2 * H)
    return L


def moved_camera(R_WC, c_w, twist):
    """The camera after moving along the camera-frame twist (v, ω) for unit time."""
    return (R_WC @ Rotation.from_rotvec(twist[3:]).as_matrix(), c_w + R_WC @ twist[:3])


def assert_agree(L: np.ndarray, L_ref: np.ndarray, rel: float = REL) -> None:
    err = np.max(np.abs(L - L_ref))
    assert err <= rel * np.max(np.abs(L_ref)), f"max error {err:.3g}\n{L}\nvs\n{L_ref}"


def desired(points_w, z_star: float):
    """a* of the layout seen level from height Z* (the desired view)."""
    pts, _ = project(points_w, *camera_pose(0.0, (0.0, 0.0), (0.0, 0.0, z_star)))
    return point_moments(pts).a


POSES = [  # yaw, tilt, camera centre
    (0.0, (0.0, 0.0), (0.0, 0.0, 0.5)),
    (0.2 * math.pi, (0.0, 0.0), (0.5, 0.5, 5.5)),
    (-1.1, (0.0, 0.0), (-0.15, 0.2, 1.3)),
    (2.5, (0.0, 0.0), (0.1, -0.3, 0.8)),
]
TILTED = [
    (0.3, (0.15, -0.1), (0.1, 0.05, 0.9)),
    (-0.6, (-0.25, 0.2), (0.4, -0.3, 2.0)),
]


@pytest.mark.parametrize("pose", POSES + TILTED)
def test_point_interaction_matrix_matches_finite_differences(pose):
    R_WC, c = camera_pose(*pose)
    pts, Z = project(QUAD, R_WC, c)

    def f(tw):
        return project(QUAD, *moved_camera(R_WC, c, tw))[0].reshape(-1)

    assert_agree(point_interaction_matrix(pts, Z), fd_matrix(f, 2 * len(QUAD)))


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("pose", POSES)
def test_features_mean_what_the_paper_says_on_a_parallel_plane(layout, pose):
    """a_n is the depth, (x_n, y_n) the camera-frame position of the centroid, α turns with
    yaw — the properties (21) and (28) are chosen for."""
    P = LAYOUTS[layout]
    z_star = 0.5
    a_star = desired(P, z_star)
    R_WC, c = camera_pose(*pose)
    pts, Z = project(P, R_WC, c)
    s = moment_features(pts, a_star, z_star)
    assert s.a_n == pytest.approx(Z[0], rel=1e-12)
    centroid_c = (P.mean(axis=0) - c) @ R_WC
    assert (s.x_n, s.y_n) == pytest.approx(tuple(centroid_c[:2]), abs=1e-12)
    level = moment_features(project(P, *camera_pose(0.0, (0.0, 0.0), c))[0], a_star, z_star)
    # body yaw +ψ turns the downward camera by −ψ about its optical axis: α grows by ψ.
    assert float(wrap_alpha(s.alpha - level.alpha)) == pytest.approx(
        float(wrap_alpha(pose[0])), abs=1e-12)


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("pose", POSES)
def test_closed_form_interaction_matrix_matches_finite_differences(layout, pose):
    """(25) and (31), with the re-derived α_wx, α_wy: exact on a plane parallel to the image."""
    P = LAYOUTS[layout]
    z_star = 0.7
    a_star = desired(P, z_star)
    R_WC, c = camera_pose(*pose)
    pts, Z = project(P, R_WC, c)

    def f(tw):
        return moment_features(project(P, *moved_camera(R_WC, c, tw))[0], a_star,
                               z_star).vector

    L_fd = fd_matrix(f, 4)
    a_n = moment_features(pts, a_star, z_star).a_n
    assert_agree(moment_interaction_matrix(pts, a_n), L_fd)
    assert_agree(exact_moment_interaction_matrix(pts, Z, a_star, z_star), L_fd)


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("pose", TILTED)
def test_tilted_plane_exact_form_and_closed_form_rotation_block(layout, pose):
    """When the camera tilts the chain-rule form stays exact; the closed form's rotational
    block (depth-free) stays exact too, and only its translational block drifts — the
    parallel-plane approximation the paper relies on (end of §4.3)."""
    P = LAYOUTS[layout]
    z_star = 0.7
    a_star = desired(P, z_star)
    R_WC, c = camera_pose(*pose)
    pts, Z = project(P, R_WC, c)

    def f(tw):
        return moment_features(project(P, *moved_camera(R_WC, c, tw))[0], a_star,
                               z_star).vector

    L_fd = fd_matrix(f, 4)
    assert_agree(exact_moment_interaction_matrix(pts, Z, a_star, z_star), L_fd)
    L_closed = moment_interaction_matrix(pts, moment_features(pts, a_star, z_star).a_n)
    assert_agree(L_closed[:, 3:], L_fd[:, 3:])
    # x_n, y_n, a_n: a first-order error of the order of the tilt (0.1–0.3 rad here). α's
    # row drifts by more, ∝ a/√d: large for nearly isotropic layouts (docs/seed001_ibvs.md).
    drift = np.max(np.abs(L_closed[:3, :3] - L_fd[:3, :3]))
    assert 1e-3 < drift < 0.2


def printed_alpha_terms(m, beta: float, gamma: float, slips: bool) -> tuple[float, float]:
    """α_wx, α_wy as printed below (31) (slips=True) or as in Tahri & Chaumette / ViSP."""
    mu, xg, yg = m.mu, m.xg, m.yg
    d = (mu[2, 0] - mu[0, 2]) ** 2 + 4 * mu[1, 1] ** 2
    last_x = (mu[2, 0] - mu[0, 2]) if slips else (mu[2, 0] + mu[0, 2])
    awx = (beta * (mu[1, 2] * (mu[2, 0] - mu[0, 2]) + mu[1, 1] * (mu[0, 3] - mu[2, 1]))
           + gamma * xg * (mu[0, 2] * (mu[2, 0] - mu[0, 2]) - 2 * mu[1, 1] ** 2)
           + gamma * yg * mu[1, 1] * last_x) / d
    awy = (beta * (mu[2, 1] * (mu[0, 2] - mu[2, 0]) + mu[1, 1] * (mu[3, 0] - mu[1, 2]))
           + gamma * xg * mu[1, 1] * (mu[2, 0] + mu[0, 2])
           + gamma * (1.0 if slips else yg) * (mu[2, 0] * (mu[0, 2] - mu[2, 0])
                                               - 2 * mu[1, 1] ** 2)) / d
    return awx, awy


def test_printed_alpha_terms_deviate_and_ours_do_not():
    """The deviation record for α: the seed's print is wrong, Tahri & Chaumette's β = 4,
    γ = 2 (as in ViSP's discrete case) is exactly twice the truth for point sets."""
    R_WC, c = camera_pose(*TILTED[0])
    pts, _ = project(QUAD, R_WC, c)
    a_star = desired(QUAD, 0.7)

    def f(tw):
        return moment_features(project(QUAD, *moved_camera(R_WC, c, tw))[0], a_star,
                               0.7).alpha

    fd = np.array([(f(e * H) - f(-e * H)) / (2 * H) for e in np.eye(6)[3:5]])
    m = point_moments(pts)
    ours = np.array(alpha_rotational_terms(m))
    assert np.max(np.abs(ours - fd)) <= REL * np.max(np.abs(fd))
    tahri = np.array(printed_alpha_terms(m, 4.0, 2.0, slips=False))
    assert tahri == pytest.approx(2 * fd, rel=1e-6)
    printed = np.array(printed_alpha_terms(m, 4.0, 2.0, slips=True))
    assert np.max(np.abs(printed - fd)) > 0.1 * np.max(np.abs(fd))


def body_pose_to_camera(R_WB, p_WB, t_BC):
    return R_WB @ DOWNWARD_CAMERA_R_CB.T, p_WB + R_WB @ t_BC


@pytest.mark.parametrize("t_BC", [(0.0, 0.0, 0.0), (0.03, -0.02, -0.06)])
def test_body_interaction_matrix_is_L_times_cSr(t_BC):
    """P = L·cS_r (16)–(17) against moving the *body* along each body-frame twist; with
    cR_r = diag(1, −1, −1) the translational blocks are (41) and (37), not (26)/(32)."""
    t_BC = np.asarray(t_BC)
    R_WB = Rotation.from_euler("z", 0.4).as_matrix()
    p_WB = np.array([0.2, -0.1, 1.5])
    z_star = 0.5
    a_star = desired(QUAD, z_star)

    def feats(R, p):
        return moment_features(project(QUAD, *body_pose_to_camera(R, p, t_BC))[0], a_star,
                               z_star)

    def f(tw):
        R = R_WB @ Rotation.from_rotvec(tw[3:]).as_matrix()
        return feats(R, p_WB + R_WB @ tw[:3]).vector

    P_fd = fd_matrix(f, 4)
    pts, _ = project(QUAD, *body_pose_to_camera(R_WB, p_WB, t_BC))
    L = moment_interaction_matrix(pts, feats(R_WB, p_WB).a_n)
    P = body_interaction_matrix(L, DOWNWARD_CAMERA_R_CB, t_BC)
    assert_agree(P, P_fd)
    P_sh1_41 = np.array([[-1.0, 0, 0], [0, 1.0, 0]])  # (41), transposed back
    P_sv1_37 = np.array([[0, 0, 1.0], [0, 0, 0]])  # (37), transposed back
    np.testing.assert_allclose(P[0:2, :3], P_sh1_41, atol=1e-12)
    np.testing.assert_allclose(P[2:4, :3], P_sv1_37, atol=1e-12)
    # (24)/(26) and (30)/(32) print the opposite sign: a body climbing (+ʳv_z) must *grow*
    # a_n = Z, and a body moving along +ʳv_x must *shrink* x_n = X_g.
    assert P_fd[2, 2] > 0.99 and P_fd[0, 0] < -0.99


def test_alpha_wrap_and_bad_input():
    assert float(wrap_alpha(math.pi - 0.1)) == pytest.approx(-0.1)
    assert float(wrap_alpha(-math.pi / 2 - 0.05)) == pytest.approx(math.pi / 2 - 0.05)
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]) * 0.2
    with pytest.raises(ValueError, match="isotropic"):
        moment_features(square, 0.1, 1.0)
    with pytest.raises(ValueError, match="shape"):
        moment_features(np.zeros((2, 2)), 0.1, 1.0)
    with pytest.raises(ValueError, match="a_star"):
        moment_features(QUAD[:, :2], 0.0, 1.0)
    with pytest.raises(ValueError, match="depths"):
        point_interaction_matrix(QUAD[:, :2], -1.0)
