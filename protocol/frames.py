"""Frame conventions and the conversions between them — the one place they live.

Paper frame (seed 000): inertial frame I with z **up**; body frame B with x toward the front
main rotor M1, y toward the left rotor M4, z up. Attitude η = (ψ, θ, φ): Euler Z–Y–X, ψ about
z, θ about y, φ about x; R (eq. 24) maps body vectors to inertial ones.

MAVLink uses NED (x north, y east, z down) for the local frame and FRD (forward, right, down)
for the body. With the scenario's x axis taken as north, paper → NED is the fixed rotation
diag(1, −1, −1) for positions/velocities and paper body → FRD is the same diag(1, −1, −1);
Euler angles then map as roll' = φ, pitch' = −θ, yaw' = −ψ.

Cameras use OpenCV's frame: x right in the image, y down, z along the optical axis.

Seed 002 (Beard's quadrotor) works in NED itself: inertial x north, y east, z down; body FRD
(x out the nose, y out the right rotor, z out the belly); Euler 3-2-1 (ψ, θ, φ) — the same
Z–Y–X sequence as eq. (24), so `euler_zyx_to_R(ψ, θ, φ)` is Beard's R_b^v (body → NED) and its
transpose his R_v^b. Its vehicle-1 frame v1 is NED turned by the heading ψ; its downward camera
has x out the right rotor, y toward the back and z along the body z axis (`body_to_down_camera`).
RotorPy's world (z up) and body (x forward, y left, z up) frames are seed 000's paper frames:
`ned_to_paper`, `mavlink_euler_to_paper` and `zup_rotation_to_ned` map between them and NED/FRD.
"""

from __future__ import annotations

import math

import numpy as np

PAPER_TO_NED = np.diag([1.0, -1.0, -1.0])


def euler_zyx_to_R(psi: float, theta: float, phi: float) -> np.ndarray:
    """Rotation body → inertial from Z–Y–X Euler angles, eq. (24)."""
    cps, sps = math.cos(psi), math.sin(psi)
    cth, sth = math.cos(theta), math.sin(theta)
    cph, sph = math.cos(phi), math.sin(phi)
    return np.array(
        [
            [cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
            [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
            [-sth, cth * sph, cth * cph],
        ]
    )


def R_to_euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of eq. (24): (ψ, θ, φ) from a body → inertial rotation matrix."""
    theta = -math.asin(max(-1.0, min(1.0, float(R[2, 0]))))
    psi = math.atan2(float(R[1, 0]), float(R[0, 0]))
    phi = math.atan2(float(R[2, 1]), float(R[2, 2]))
    return psi, theta, phi


def quat_to_R(q: tuple[float, float, float, float]) -> np.ndarray:
    """Unit quaternion (w, x, y, z), body → inertial, to a rotation matrix."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler_zyx_to_quat(psi: float, theta: float, phi: float) -> tuple[float, float, float, float]:
    """Z–Y–X Euler angles to the unit quaternion (w, x, y, z) of the same rotation."""
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler_zyx(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Unit quaternion (w, x, y, z) to Z–Y–X Euler angles (ψ, θ, φ)."""
    w, x, y, z = q
    s = 2.0 * (w * y - z * x)
    theta = math.asin(max(-1.0, min(1.0, s)))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return psi, theta, phi


def euler_rates_to_body_rates(
    psi_dot: float, theta_dot: float, phi_dot: float, theta: float, phi: float
) -> tuple[float, float, float]:
    """Ω = W_η η̇ (the paper's Jacobian, section V): Euler rates → body rates (p, q, r)."""
    sth, cth = math.sin(theta), math.cos(theta)
    sph, cph = math.sin(phi), math.cos(phi)
    p = phi_dot - psi_dot * sth
    q = theta_dot * cph + psi_dot * cth * sph
    r = psi_dot * cth * cph - theta_dot * sph
    return p, q, r


def body_rates_to_euler_rates(
    p: float, q: float, r: float, theta: float, phi: float
) -> tuple[float, float, float]:
    """η̇ = W_η⁻¹ Ω: body rates → (ψ̇, θ̇, φ̇). Singular at θ = ±90°."""
    sph, cph = math.sin(phi), math.cos(phi)
    cth = math.cos(theta)
    tth = math.tan(theta)
    psi_dot = (q * sph + r * cph) / cth
    theta_dot = q * cph - r * sph
    phi_dot = p + (q * sph + r * cph) * tth
    return psi_dot, theta_dot, phi_dot


def wrap_pi(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


def paper_to_ned(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Inertial paper-frame vector (z up) to NED (and body paper → FRD: the same map)."""
    return (v[0], -v[1], -v[2])


def ned_to_paper(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """NED vector to the paper's inertial frame (the map is its own inverse)."""
    return (v[0], -v[1], -v[2])


def paper_euler_to_mavlink(psi: float, theta: float, phi: float) -> tuple[float, float, float]:
    """Paper (ψ, θ, φ) → MAVLink (roll, pitch, yaw) in NED/FRD, radians."""
    return (phi, -theta, wrap_pi(-psi))


def mavlink_euler_to_paper(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """MAVLink (roll, pitch, yaw) → paper (ψ, θ, φ)."""
    return (wrap_pi(-yaw), -pitch, roll)


# -- seed 002: NED, the vehicle-1 frame, the downward camera ------------------------------------
def ned_to_v1(north: float, east: float, psi: float) -> tuple[float, float]:
    """A horizontal NED vector resolved in the vehicle-1 frame: R_v^{v1}(ψ) (seed 002, §1.2.3)."""
    c, s = math.cos(psi), math.sin(psi)
    return (c * north + s * east, -s * north + c * east)


def v1_to_ned(x: float, y: float, psi: float) -> tuple[float, float]:
    """A horizontal vehicle-1 vector resolved in NED: R_{v1}^v(ψ) = R_v^{v1}(ψ)ᵀ."""
    c, s = math.cos(psi), math.sin(psi)
    return (c * x - s * y, s * x + c * y)


def body_to_down_camera(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Body FRD → seed 002's downward camera: x_c = y_b (right), y_c = −x_b (back), z_c = z_b.

    This is R_g^c R_b^g of seed 002 §6.6, [[0, 1, 0], [−1, 0, 0], [0, 0, 1]]; in the image, x is
    to the right and y down (toward the back of the aircraft), as in OpenCV.
    """
    return (v[1], -v[0], v[2])


def down_camera_to_body(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Inverse of `body_to_down_camera`."""
    return (-v[1], v[0], v[2])


def zup_rotation_to_ned(R: np.ndarray) -> np.ndarray:
    """A body → world rotation between z-up frames (paper / RotorPy: x fwd, y left, z up) as the
    same rotation between FRD and NED: D R D with D = diag(1, −1, −1). Its own inverse."""
    return PAPER_TO_NED @ np.asarray(R, dtype=float) @ PAPER_TO_NED


def R_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix → unit quaternion (w, x, y, z), w ≥ 0 (through the Z–Y–X angles)."""
    q = euler_zyx_to_quat(*R_to_euler_zyx(np.asarray(R, dtype=float)))
    return q if q[0] >= 0 else (-q[0], -q[1], -q[2], -q[3])


def camera_motion_to_body_pose(R_c0c1: np.ndarray, p_c0: np.ndarray, R_BC: np.ndarray,
                               p0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Seed 003 §6.1's camera motion → the body's pose in the pad frame P.

    (R_c0c1, p_c0): the current camera relative to the reference camera (the reference image
    was taken with the body at p0, level and aligned with P: R_PB0 = I), p_c0 in the reference
    camera's axes; R_BC: camera axes in body coordinates (columns); camera at the body origin.
    Then R_PC0 = R_BC, so R_PB = R_BC R_c0c1 R_BCᵀ and p = p0 + R_BC p_c0.
    """
    Rbc = np.asarray(R_BC, dtype=float)
    return (Rbc @ np.asarray(R_c0c1, float) @ Rbc.T,
            np.asarray(p0, float) + Rbc @ np.asarray(p_c0, float))
