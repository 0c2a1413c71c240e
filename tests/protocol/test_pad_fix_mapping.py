"""Seed 003's pad fix on the wire: LANDING_TARGET and VISION_SPEED_ESTIMATE as pymavlink bytes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from scipy.spatial.transform import Rotation

from protocol.frames import R_to_quat, camera_motion_to_body_pose, quat_to_R
from protocol.landing_fix import PadFix, PadVelocity
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.mavlink_mapping import (
    msg_to_pad_fix,
    msg_to_pad_velocity,
    msg_to_target_sighting,
    pad_fix_to_msg,
    pad_velocity_to_msg,
)
from protocol.transports.memory import InMemoryPair


def _through_bytes(msg):
    a, b = InMemoryPair("t")
    tx = MavlinkEndpoint(a, sysid=255, compid=190)
    rx = MavlinkEndpoint(b, sysid=1, compid=1)
    frame = tx.send(msg)
    out = rx.feed(frame)
    assert len(out) == 1 and rx.crc_errors == 0
    return out[0], frame


def test_landing_target_carries_the_pad_centre_in_body_frd_by_hand():
    # vehicle at (1, 2, −3) in the pad frame, yawed +90°: body x = pad y, body y = −pad x.
    q = R_to_quat(Rotation.from_euler("z", 90, degrees=True).as_matrix())
    fix = PadFix(exposure_us=1_234_567, position_m=(1.0, 2.0, -3.0), quaternion=q,
                 distance_m=3.0)
    msg, frame = _through_bytes(pad_fix_to_msg(fix))
    assert msg.get_type() == "LANDING_TARGET" and frame[0] == 0xFD  # MAVLink 2
    # pad centre relative to the vehicle: (−1, −2, 3) in pad axes → body (−2, 1, 3)
    assert (msg.x, msg.y, msg.z) == pytest.approx((-2.0, 1.0, 3.0), abs=1e-6)
    assert msg.time_usec == 1_234_567 and msg.frame == mavlink2.MAV_FRAME_BODY_FRD
    assert msg.target_num == 1 and msg.position_valid == 1
    # q is the pad's orientation in the body frame: a −90° yaw
    R_BP = quat_to_R(tuple(msg.q))
    assert R_BP == pytest.approx(Rotation.from_euler("z", -90, degrees=True).as_matrix(),
                                 abs=1e-6)
    back = msg_to_pad_fix(msg)
    assert back.position_m == pytest.approx(fix.position_m, abs=1e-5)
    assert quat_to_R(back.quaternion) == pytest.approx(quat_to_R(q), abs=1e-6)
    assert back.exposure_us == fix.exposure_us and back.distance_m == pytest.approx(3.0)


def test_pad_fix_round_trip_random_poses():
    rng = np.random.default_rng(3)
    for _ in range(30):
        R = Rotation.from_rotvec(rng.normal(0, 0.4, 3)).as_matrix()
        p = tuple(rng.uniform(-3, 3, 3) - np.array([0, 0, 4]))
        fix = PadFix(int(rng.integers(0, 2**40)), p, R_to_quat(R), 4.0)
        back = msg_to_pad_fix(_through_bytes(pad_fix_to_msg(fix))[0])
        assert back.position_m == pytest.approx(p, abs=2e-5)  # float32 on the wire
        assert quat_to_R(back.quaternion) == pytest.approx(R, abs=1e-6)


def test_velocity_message_and_rejections():
    v = PadVelocity(t_us=99, velocity_m_s=(0.1, -0.2, 0.3))
    msg, _ = _through_bytes(pad_velocity_to_msg(v))
    assert msg.get_type() == "VISION_SPEED_ESTIMATE" and math.isnan(msg.covariance[0])
    back = msg_to_pad_velocity(msg)
    assert back.t_us == 99 and back.velocity_m_s == pytest.approx((0.1, -0.2, 0.3), abs=1e-7)
    # the stereo target's LANDING_TARGET (target 0, q unknown) is not a pad fix, and vice versa
    stereo = mavlink2.MAVLink_landing_target_message(
        time_usec=1, target_num=0, frame=mavlink2.MAV_FRAME_BODY_FRD, angle_x=0, angle_y=0,
        distance=1, size_x=0, size_y=0, x=0, y=0, z=1, q=(0, 0, 0, 0), position_valid=1)
    with pytest.raises(ValueError, match="not a body-FRD fix of the landing pad"):
        msg_to_pad_fix(stereo)
    bad_q = pad_fix_to_msg(PadFix(1, (0, 0, -1), (1, 0, 0, 0), 1.0))
    bad_q.q = (0.5, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="unit quaternion"):
        msg_to_pad_fix(bad_q)
    with pytest.raises(ValueError, match="VISION_SPEED_ESTIMATE"):
        msg_to_pad_velocity(stereo)
    msg_to_target_sighting(stereo)  # the stereo mapping still reads its own


def test_camera_motion_to_body_pose_by_hand():
    # forward mount (R_BC = I) is trivial; seed 002's mount: x_c = body right, y_c = body back
    R_BC = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # the camera moved 1 m along its own x (body right = pad y) and 0.5 m along its z (down)
    R, p = camera_motion_to_body_pose(np.eye(3), np.array([1.0, 0.0, 0.5]), R_BC,
                                      np.array([0.0, 0.0, -1.0]))
    assert p == pytest.approx([0.0, 1.0, -0.5]) and R == pytest.approx(np.eye(3))
    # a camera yaw of +30° about its optical axis is a body yaw of +30° (same axis)
    Rc = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    R, _ = camera_motion_to_body_pose(Rc, np.zeros(3), R_BC, np.zeros(3))
    assert R == pytest.approx(Rc, abs=1e-12)


def test_R_to_quat_against_scipy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = Rotation.from_rotvec(rng.normal(0, 1.0, 3)).as_matrix()
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        assert np.array(R_to_quat(R)) == pytest.approx(ref, abs=1e-9)
