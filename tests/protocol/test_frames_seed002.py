"""The seed-002 frame maps in protocol/frames.py: vehicle-1, the downward camera, z-up ↔ NED."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.frames import (
    R_to_euler_zyx,
    body_to_down_camera,
    down_camera_to_body,
    euler_zyx_to_R,
    mavlink_euler_to_paper,
    ned_to_v1,
    v1_to_ned,
    zup_rotation_to_ned,
)


def test_vehicle_1_frame() -> None:
    # Heading east (ψ = 90°): a vector pointing north is on the vehicle's left (−y in v1).
    assert ned_to_v1(1.0, 0.0, math.pi / 2) == pytest.approx((0.0, -1.0))
    assert ned_to_v1(0.0, 1.0, math.pi / 2) == pytest.approx((1.0, 0.0))
    assert v1_to_ned(*ned_to_v1(0.3, -1.2, 0.7), 0.7) == pytest.approx((0.3, -1.2))
    # It is R_v^{v1}(ψ): the top-left block of euler_zyx_to_R(ψ, 0, 0)ᵀ.
    R = euler_zyx_to_R(0.7, 0.0, 0.0).T
    assert ned_to_v1(0.3, -1.2, 0.7) == pytest.approx(tuple(R[:2, :2] @ [0.3, -1.2]))


def test_down_camera_is_the_seeds_gimbal_product() -> None:
    R_gc = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]])  # R_g^c (§6.6)
    R_bg = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # R_b^g
    v = (0.3, -0.7, 2.0)
    assert body_to_down_camera(v) == pytest.approx(tuple(R_gc @ R_bg @ v))
    assert down_camera_to_body(body_to_down_camera(v)) == pytest.approx(v)


def test_zup_rotation_maps_like_the_mavlink_euler_map() -> None:
    """D R D turns a z-up (paper/RotorPy) attitude into the same physical attitude in NED/FRD,
    whose Euler angles are those of the existing paper ↔ MAVLink map."""
    psi, theta, phi = 0.4, -0.2, 0.3  # NED/FRD
    R_zup = zup_rotation_to_ned(euler_zyx_to_R(psi, theta, phi))
    assert R_to_euler_zyx(R_zup) == pytest.approx(mavlink_euler_to_paper(phi, theta, psi))
    assert zup_rotation_to_ned(R_zup) == pytest.approx(euler_zyx_to_R(psi, theta, phi))
