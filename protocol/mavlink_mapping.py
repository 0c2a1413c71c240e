"""The one module that turns project records into MAVLink 2 `common` messages and back.

Inside the emulator everything is SI, in the paper's frames (inertial z up; body x to M1,
y to M4, z up; Euler Z–Y–X η = (ψ, θ, φ), eq. 24) and stamped in integer µs. On the wire
MAVLink wants NED/FRD, roll/pitch/yaw, and its own units (ms, cm/s, mG, degE7, d%…). Every
frame change goes through `protocol.frames`; every unit change lives here, next to the
message it belongs to, so that a field's meaning is defined exactly once.

Conventions, per message:

* ``*_to_msg(record) -> MAVLink_*_message`` builds an unsent message (the endpoint packs it
  with its own system/component ids and sequence number); ``msg_to_*(msg) -> record``
  reads a received one and raises ValueError if the message has another type.
* Timestamps: ``time_usec`` fields carry the record's µs stamp unchanged (SERVO_OUTPUT_RAW's
  is only 32 bits: it wraps every 71.6 min, see `unwrap_u32_us`); ``time_boot_ms`` fields
  carry ``t_us // 1000`` and come back as ms × 1000 — sub-ms detail is lost on purpose.
  Which clock a stamp is from (session or an MCU's local view) is the caller's choice.
* Floats travel as float32: about 7 significant digits survive a round trip.
* Angles come back wrapped to (−π, π].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from protocol.frames import (
    PAPER_TO_NED,
    body_rates_to_euler_rates,
    euler_rates_to_body_rates,
    euler_zyx_to_quat,
    mavlink_euler_to_paper,
    ned_to_paper,
    paper_euler_to_mavlink,
    paper_to_ned,
    quat_to_euler_zyx,
    quat_to_R,
)
from protocol.landing_fix import PadFix, PadVelocity
from protocol.records import AttitudeEstimate, ImuSample, PositionMeasurement, TargetSighting
from protocol.telemetry_records import (
    CommandAck,
    CommandLong,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    MotorOutputs,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    StatusText,
    SystemStatus,
    TimeSync,
    VehicleTruth,
)

Message = mavlink2.MAVLink_message

MAV_CMD_COMPONENT_ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_NAV_LAND = mavlink2.MAV_CMD_NAV_LAND
ARM_FORCE_MAGIC = 21196.0  # param2 of COMPONENT_ARM_DISARM that bypasses pre-arm checks
PARAM_ID_LEN = 16
STATUSTEXT_LEN = 50
STANDARD_GRAVITY = 9.80665  # m/s², the "G" of HIL_STATE_QUATERNION's mG
EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius, for the flat-earth truth origin
_U16_MAX = 0xFFFF
_U32 = 1 << 32
_I64_MAX = (1 << 63) - 1
_IMU_FIELDS_UPDATED = 0x1FF  # HIGHRES_IMU_UPDATED_{X,Y,Z}{ACC,GYRO,MAG}


# ------------------------------------------------------------------------------------------
# Helpers: enum names, integer ranges, times


def _enum_tables(enum: str, prefixes: Sequence[str]) -> tuple[dict[str, int], dict[int, str]]:
    by_name: dict[str, int] = {}
    by_value: dict[int, str] = {}
    for value, entry in mavlink2.enums[enum].items():
        if entry.name.endswith("_ENUM_END"):
            continue
        short = entry.name
        for prefix in prefixes:
            if short.startswith(prefix):
                short = short[len(prefix) :]
                break
        by_name[short.lower()] = value
        by_value[value] = short.lower()
    return by_name, by_value


_ENUMS = {
    "MAV_TYPE": _enum_tables("MAV_TYPE", ("MAV_TYPE_",)),
    "MAV_STATE": _enum_tables("MAV_STATE", ("MAV_STATE_",)),
    "MAV_RESULT": _enum_tables("MAV_RESULT", ("MAV_RESULT_",)),
    "MAV_SEVERITY": _enum_tables("MAV_SEVERITY", ("MAV_SEVERITY_",)),
    "MAV_CMD": _enum_tables("MAV_CMD", ("MAV_CMD_",)),
    "MAV_SYS_STATUS_SENSOR": _enum_tables(
        "MAV_SYS_STATUS_SENSOR", ("MAV_SYS_STATUS_SENSOR_", "MAV_SYS_STATUS_")
    ),
    "MAV_LANDED_STATE": _enum_tables("MAV_LANDED_STATE", ("MAV_LANDED_STATE_",)),
    "MAV_VTOL_STATE": _enum_tables("MAV_VTOL_STATE", ("MAV_VTOL_STATE_",)),
}

_STAB = mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
_GUIDED = mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
#: The vehicle's flight modes: name → (HEARTBEAT custom_mode, standard base_mode flags).
#: The numbers are ArduCopter's, because pymavlink's `mavutil.mode_string_v10` (and so
#: MAVProxy) names a multirotor's custom_mode from ArduCopter's table whatever the
#: `autopilot` field says; QGroundControl's generic plugin shows "Custom:0x<n>" instead.
#: guided = servoing on vision to the (GCS-settable) setpoint; alt_hold = attitude and
#: altitude held, no lateral control (vision failsafe hold); land = descending to disarm.
FLIGHT_MODES: dict[str, tuple[int, int]] = {
    "guided": (4, _STAB | _GUIDED),
    "alt_hold": (2, _STAB),
    "land": (9, _STAB | _GUIDED),
}
_FLIGHT_MODE_NAMES = {number: name for name, (number, _) in FLIGHT_MODES.items()}


def _enum_value(enum: str, name: str) -> int:
    by_name = _ENUMS[enum][0]
    try:
        return by_name[name.lower()]
    except KeyError:
        raise ValueError(f"{name!r} is not a {enum} name; known: {sorted(by_name)}") from None


def _enum_name(enum: str, value: int) -> str:
    return _ENUMS[enum][1].get(value, f"unknown_{value}")


def sensor_mask(*names: str) -> int:
    """MAV_SYS_STATUS_SENSOR bit set from short names: ``sensor_mask("3d_gyro", "3d_accel")``."""
    mask = 0
    for name in names:
        mask |= _enum_value("MAV_SYS_STATUS_SENSOR", name)
    return mask


def sensor_names(mask: int) -> tuple[str, ...]:
    """The short MAV_SYS_STATUS_SENSOR names of the bits set in `mask` (inverse of
    `sensor_mask`), lowest bit first."""
    return tuple(name for value, name in sorted(_ENUMS["MAV_SYS_STATUS_SENSOR"][1].items())
                 if value & mask and value & (value - 1) == 0)


def command_name(command: int) -> str:
    """Short lower-case MAV_CMD name of a command number (``400`` → ``component_arm_disarm``)."""
    return _enum_name("MAV_CMD", command)


def _int_in(value: int, lo: int, hi: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f"{what}={value} outside {lo}..{hi}")
    return value


def _usec(t_us: int, what: str = "t_us") -> int:
    return _int_in(t_us, 0, (1 << 64) - 1, what)


def _boot_ms(t_us: int) -> int:
    """time_boot_ms from a µs stamp: floored to ms, wrapping at 2³² ms like the field."""
    return (_usec(t_us) // 1000) % _U32


def _clamp_int(x: float, lo: int, hi: int) -> int:
    if not math.isfinite(x):
        return 0
    return max(lo, min(hi, int(round(x))))


def _vec3(v: Sequence[float]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _expect(msg: Message, msg_type: str) -> None:
    if msg.get_type() != msg_type:
        raise ValueError(f"expected a {msg_type} message, got {msg.get_type()}")


def unwrap_u32_us(value: int, reference_us: int) -> int:
    """The µs stamp ≡ `value` (mod 2³²) nearest `reference_us` — undoes a 32-bit wrap."""
    base = reference_us - (reference_us % _U32)
    candidates = (base - _U32 + value, base + value, base + _U32 + value)
    return min(candidates, key=lambda c: abs(c - reference_us))


# ------------------------------------------------------------------------------------------
# VISION_POSITION_ESTIMATE (uplink: ground station → MCU2)

# Indices of the position block in the 21-float upper triangle of the 6×6 pose covariance
# (row-major: row 0 holds entries 0..5, row 1 holds 6..10, row 2 holds 11..14, …).
_COV_XYZ = {(0, 0): 0, (0, 1): 1, (0, 2): 2, (1, 1): 6, (1, 2): 7, (2, 2): 11}
_COV_ANGLE = [i for i in range(21) if i not in _COV_XYZ.values()]


def vision_position_to_msg(
    rec: PositionMeasurement, position_cov_m2: np.ndarray | None = None
) -> mavlink2.MAVLink_vision_position_estimate_message:
    """PositionMeasurement → VISION_POSITION_ESTIMATE; ``usec`` is the exposure time.

    Position goes paper → NED. Yaw is sent when measured and NaN otherwise; roll and pitch
    are not measured by the vision system and go out as 0 (the message has no "unknown"
    for them, and receivers build a quaternion from all three). An optional 3×3 position
    covariance (paper frame, m²) fills the position block of ``covariance``; without one
    its first element is NaN, the spec's "unknown".
    """
    x, y, z = paper_to_ned(_vec3(rec.position_m))
    yaw = math.nan if rec.yaw_rad is None else paper_euler_to_mavlink(rec.yaw_rad, 0.0, 0.0)[2]
    cov = [0.0] * 21
    if position_cov_m2 is None:
        cov[0] = math.nan
    else:
        c = np.asarray(position_cov_m2, dtype=float)
        if c.shape != (3, 3):
            raise ValueError(f"position covariance must be 3×3, got shape {c.shape}")
        c_ned = PAPER_TO_NED @ c @ PAPER_TO_NED.T
        for (i, j), k in _COV_XYZ.items():
            cov[k] = float(c_ned[i, j])
        for k in _COV_ANGLE:
            cov[k] = math.nan
    return mavlink2.MAVLink_vision_position_estimate_message(
        usec=_usec(rec.exposure_us, "exposure_us"),
        x=x,
        y=y,
        z=z,
        roll=0.0,
        pitch=0.0,
        yaw=yaw,
        covariance=cov,
        reset_counter=0,
    )


def msg_to_vision_position(msg: Message, source: str = "stereo") -> PositionMeasurement:
    """VISION_POSITION_ESTIMATE → PositionMeasurement (paper frame; NaN yaw → None).

    The wire does not say which pipeline produced the fix; `source` labels it.
    """
    _expect(msg, "VISION_POSITION_ESTIMATE")
    yaw = None
    if math.isfinite(msg.yaw):
        yaw = mavlink_euler_to_paper(0.0, 0.0, msg.yaw)[0]
    return PositionMeasurement(
        exposure_us=int(msg.usec),
        position_m=ned_to_paper((msg.x, msg.y, msg.z)),
        yaw_rad=yaw,
        source=source,
    )


def msg_to_position_covariance(msg: Message) -> np.ndarray | None:
    """The 3×3 position covariance (paper frame, m²) of a VISION_POSITION_ESTIMATE, or None."""
    _expect(msg, "VISION_POSITION_ESTIMATE")
    cov = list(msg.covariance)
    if not cov or not math.isfinite(cov[0]):
        return None
    c = np.zeros((3, 3))
    for (i, j), k in _COV_XYZ.items():
        c[i, j] = c[j, i] = cov[k]
    return PAPER_TO_NED.T @ c @ PAPER_TO_NED


# ------------------------------------------------------------------------------------------
# LANDING_TARGET (uplink: ground station → MCU2), the paper's measurement

LANDING_TARGET_FRAME = mavlink2.MAV_FRAME_BODY_FRD


def target_sighting_to_msg(rec: TargetSighting) -> mavlink2.MAVLink_landing_target_message:
    """TargetSighting → LANDING_TARGET (``time_usec`` = exposure, MAV_FRAME_BODY_FRD).

    The common dialect's message for "a target seen in the vehicle's own frame" (precision
    landing uses it the same way): x, y, z the target centre in body FRD (paper body → FRD
    through `protocol.frames`), ``position_valid`` = 1, type VISION_FIDUCIAL. The target's
    orientation is not measured (the IMU gives the aircraft's): ``q`` is sent as (0, 0, 0, 0),
    not a valid quaternion — "unknown", never a claimed zero rotation.
    """
    x, y, z = paper_to_ned(_vec3(rec.position_body_m))  # paper body → FRD: the same map
    return mavlink2.MAVLink_landing_target_message(
        time_usec=_usec(rec.exposure_us, "exposure_us"),
        target_num=0,
        frame=LANDING_TARGET_FRAME,
        angle_x=float(rec.angle_x_rad),
        angle_y=float(rec.angle_y_rad),
        distance=float(rec.distance_m),
        size_x=float(rec.size_x_rad),
        size_y=float(rec.size_y_rad),
        x=x,
        y=y,
        z=z,
        q=(0.0, 0.0, 0.0, 0.0),
        type=mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL,
        position_valid=1,
    )


def msg_to_target_sighting(msg: Message, source: str = "stereo") -> TargetSighting:
    """LANDING_TARGET → TargetSighting (paper body frame). Only a body-FRD position with
    ``position_valid`` set is a sighting; anything else raises ValueError."""
    _expect(msg, "LANDING_TARGET")
    if int(msg.frame) != LANDING_TARGET_FRAME or int(msg.position_valid) != 1:
        raise ValueError("LANDING_TARGET without a valid body-FRD position")
    return TargetSighting(
        exposure_us=int(msg.time_usec),
        position_body_m=ned_to_paper((msg.x, msg.y, msg.z)),
        angle_x_rad=float(msg.angle_x),
        angle_y_rad=float(msg.angle_y),
        distance_m=float(msg.distance),
        size_x_rad=float(msg.size_x),
        size_y_rad=float(msg.size_y),
        source=source,
    )


# ------------------------------------------------------------------------------------------
# LANDING_TARGET + VISION_SPEED_ESTIMATE for seed 003's pad (uplink: ground station → vehicle)

#: LANDING_TARGET.target_num of the seed-003 landing pad (the stereo target is 0).
PAD_TARGET_NUM = 1


def pad_fix_to_msg(fix: PadFix) -> mavlink2.MAVLink_landing_target_message:
    """PadFix → LANDING_TARGET (``time_usec`` = exposure, MAV_FRAME_BODY_FRD, target 1).

    The pad as the vehicle sees it: x, y, z its centre in body FRD (−R_PBᵀ p), ``q`` the pad
    frame's orientation in the body frame (R_BP = R_PBᵀ, a valid unit quaternion: the homography
    measures it), ``distance`` the height above the pad plane (d, Prop. 6.1). The body frame
    is FRD and the pad frame NED-like already, so no axis change is needed.
    """
    R_PB = quat_to_R(fix.quaternion)
    p = np.asarray(_vec3(fix.position_m), dtype=float)
    c = -(R_PB.T @ p)
    w, qx, qy, qz = fix.quaternion
    return mavlink2.MAVLink_landing_target_message(
        time_usec=_usec(fix.exposure_us, "exposure_us"),
        target_num=PAD_TARGET_NUM,
        frame=LANDING_TARGET_FRAME,
        angle_x=math.atan2(float(c[1]), float(c[2])),
        angle_y=math.atan2(-float(c[0]), float(c[2])),
        distance=float(fix.distance_m),
        size_x=0.0,
        size_y=0.0,
        x=float(c[0]), y=float(c[1]), z=float(c[2]),
        q=(float(w), float(-qx), float(-qy), float(-qz)),  # the conjugate: R_BP
        type=mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL,
        position_valid=1,
    )


def msg_to_pad_fix(msg: Message) -> PadFix:
    """LANDING_TARGET of the pad (target 1, body FRD, valid position and quaternion) → PadFix;
    anything else raises ValueError."""
    _expect(msg, "LANDING_TARGET")
    if int(msg.target_num) != PAD_TARGET_NUM or int(msg.frame) != LANDING_TARGET_FRAME \
            or int(msg.position_valid) != 1:
        raise ValueError("LANDING_TARGET is not a body-FRD fix of the landing pad")
    w, qx, qy, qz = (float(v) for v in msg.q)
    n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    if not (math.isfinite(n) and abs(n - 1.0) < 1e-3):
        raise ValueError(f"LANDING_TARGET of the pad without a unit quaternion (|q| = {n:.4g})")
    q_pb = (w / n, -qx / n, -qy / n, -qz / n)
    c = np.array([float(msg.x), float(msg.y), float(msg.z)])
    p = -(quat_to_R(q_pb) @ c)
    return PadFix(exposure_us=int(msg.time_usec), position_m=(float(p[0]), float(p[1]),
                  float(p[2])), quaternion=q_pb, distance_m=float(msg.distance),
                  pad_centre_body_m=(float(c[0]), float(c[1]), float(c[2])))


def pad_velocity_to_msg(rec: PadVelocity) -> mavlink2.MAVLink_vision_speed_estimate_message:
    """PadVelocity → VISION_SPEED_ESTIMATE (``usec`` = its instant; x, y, z = ṗ in the pad
    frame, m/s; covariance unknown: NaN first element, as the message defines)."""
    vx, vy, vz = _vec3(rec.velocity_m_s)
    return mavlink2.MAVLink_vision_speed_estimate_message(
        usec=_usec(rec.t_us, "t_us"), x=vx, y=vy, z=vz,
        covariance=(math.nan,) + (0.0,) * 8, reset_counter=0)


def msg_to_pad_velocity(msg: Message) -> PadVelocity:
    """VISION_SPEED_ESTIMATE → PadVelocity (ValueError on another type or a non-finite speed)."""
    _expect(msg, "VISION_SPEED_ESTIMATE")
    v = (float(msg.x), float(msg.y), float(msg.z))
    if not all(math.isfinite(a) for a in v):
        raise ValueError("VISION_SPEED_ESTIMATE with a non-finite speed")
    return PadVelocity(t_us=int(msg.usec), velocity_m_s=v)


# ------------------------------------------------------------------------------------------
# ATTITUDE, HIGHRES_IMU, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW (downlink)


def attitude_to_msg(rec: AttitudeEstimate) -> mavlink2.MAVLink_attitude_message:
    """AttitudeEstimate → ATTITUDE.

    Angles: paper (ψ, θ, φ) → NED (roll, pitch, yaw). Rates: MAVLink's roll/pitch/yaw
    speeds are *body* rates (what ArduPilot and PX4 send), so the paper's Euler rates are
    mapped to body rates with Ω = W_η η̇ (section V) and then to FRD.
    """
    psi, theta, phi = rec.euler_rad
    roll, pitch, yaw = paper_euler_to_mavlink(psi, theta, phi)
    psi_dot, theta_dot, phi_dot = rec.euler_rate_rad_s
    p, q, r = euler_rates_to_body_rates(psi_dot, theta_dot, phi_dot, theta, phi)
    p_frd, q_frd, r_frd = paper_to_ned((p, q, r))
    return mavlink2.MAVLink_attitude_message(
        time_boot_ms=_boot_ms(rec.t_us),
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        rollspeed=p_frd,
        pitchspeed=q_frd,
        yawspeed=r_frd,
    )


def msg_to_attitude(msg: Message) -> AttitudeEstimate:
    """ATTITUDE → AttitudeEstimate (Euler rates from body rates; singular at θ = ±90°)."""
    _expect(msg, "ATTITUDE")
    psi, theta, phi = mavlink_euler_to_paper(msg.roll, msg.pitch, msg.yaw)
    p, q, r = ned_to_paper((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    rates = body_rates_to_euler_rates(p, q, r, theta, phi)
    return AttitudeEstimate(
        t_us=int(msg.time_boot_ms) * 1000, euler_rad=(psi, theta, phi), euler_rate_rad_s=rates
    )


def imu_to_msg(rec: ImuSample, imu_id: int = 0) -> mavlink2.MAVLink_highres_imu_message:
    """ImuSample → HIGHRES_IMU: body paper frame → FRD, SI units (m/s², rad/s, gauss).

    Only the nine inertial/magnetic fields are flagged as updated; pressure and temperature
    are not measured by the paper's IMU and go out as 0.
    """
    ax, ay, az = paper_to_ned(_vec3(rec.accel_m_s2))
    gx, gy, gz = paper_to_ned(_vec3(rec.gyro_rad_s))
    mx, my, mz = paper_to_ned(_vec3(rec.mag_gauss))
    return mavlink2.MAVLink_highres_imu_message(
        time_usec=_usec(rec.t_us),
        xacc=ax,
        yacc=ay,
        zacc=az,
        xgyro=gx,
        ygyro=gy,
        zgyro=gz,
        xmag=mx,
        ymag=my,
        zmag=mz,
        abs_pressure=0.0,
        diff_pressure=0.0,
        pressure_alt=0.0,
        temperature=0.0,
        fields_updated=_IMU_FIELDS_UPDATED,
        id=_int_in(imu_id, 0, 255, "imu_id"),
    )


def msg_to_imu(msg: Message) -> ImuSample:
    """HIGHRES_IMU → ImuSample (FRD → body paper frame)."""
    _expect(msg, "HIGHRES_IMU")
    return ImuSample(
        t_us=int(msg.time_usec),
        gyro_rad_s=ned_to_paper((msg.xgyro, msg.ygyro, msg.zgyro)),
        accel_m_s2=ned_to_paper((msg.xacc, msg.yacc, msg.zacc)),
        mag_gauss=ned_to_paper((msg.xmag, msg.ymag, msg.zmag)),
    )


def local_position_to_msg(rec: LocalPosition) -> mavlink2.MAVLink_local_position_ned_message:
    """LocalPosition (paper frame) → LOCAL_POSITION_NED."""
    x, y, z = paper_to_ned(_vec3(rec.position_m))
    vx, vy, vz = paper_to_ned(_vec3(rec.velocity_m_s))
    return mavlink2.MAVLink_local_position_ned_message(
        time_boot_ms=_boot_ms(rec.t_us), x=x, y=y, z=z, vx=vx, vy=vy, vz=vz
    )


def ned_attitude_to_msg(t_us: int, euler_ned: tuple[float, float, float],
                        body_rates_frd: tuple[float, float, float]
                        ) -> mavlink2.MAVLink_attitude_message:
    """(φ, θ, ψ) of an NED/FRD vehicle (seed 002's quadrotor) and its FRD body rates →
    ATTITUDE: already MAVLink's frames, so nothing is converted."""
    roll, pitch, yaw = _vec3(euler_ned)
    p, q, r = _vec3(body_rates_frd)
    return mavlink2.MAVLink_attitude_message(time_boot_ms=_boot_ms(t_us), roll=roll,
                                             pitch=pitch, yaw=yaw, rollspeed=p,
                                             pitchspeed=q, yawspeed=r)


def ned_local_position_to_msg(t_us: int, position_ned: tuple[float, float, float],
                              velocity_ned: tuple[float, float, float]
                              ) -> mavlink2.MAVLink_local_position_ned_message:
    """A position and velocity already in an NED frame (seed 002's quadrotor: relative to
    its target) → LOCAL_POSITION_NED, unconverted."""
    x, y, z = _vec3(position_ned)
    vx, vy, vz = _vec3(velocity_ned)
    return mavlink2.MAVLink_local_position_ned_message(
        time_boot_ms=_boot_ms(t_us), x=x, y=y, z=z, vx=vx, vy=vy, vz=vz)


def msg_to_local_position(msg: Message) -> LocalPosition:
    """LOCAL_POSITION_NED → LocalPosition (paper frame)."""
    _expect(msg, "LOCAL_POSITION_NED")
    return LocalPosition(
        t_us=int(msg.time_boot_ms) * 1000,
        position_m=ned_to_paper((msg.x, msg.y, msg.z)),
        velocity_m_s=ned_to_paper((msg.vx, msg.vy, msg.vz)),
    )


def motor_outputs_to_msg(rec: MotorOutputs) -> mavlink2.MAVLink_servo_output_raw_message:
    """MotorOutputs → SERVO_OUTPUT_RAW: motor i on servo<i>_raw, unused channels 0.

    ``time_usec`` is 32-bit on this message: the stamp is sent modulo 2³².
    """
    pwm = list(rec.pwm_us)
    if len(pwm) > 16:
        raise ValueError(f"SERVO_OUTPUT_RAW carries at most 16 outputs, got {len(pwm)}")
    servos = [_int_in(v, 0, _U16_MAX, f"pwm_us[{i}]") for i, v in enumerate(pwm)]
    servos += [0] * (16 - len(servos))
    return mavlink2.MAVLink_servo_output_raw_message(
        _usec(rec.t_us) % _U32, _int_in(rec.port, 0, 255, "port"), *servos
    )


def msg_to_motor_outputs(
    msg: Message, n_outputs: int | None = None, reference_us: int | None = None
) -> MotorOutputs:
    """SERVO_OUTPUT_RAW → MotorOutputs.

    `n_outputs` keeps exactly that many channels (the vehicle's motor count); None keeps
    channels up to the last non-zero one. `reference_us` (e.g. the receiver's clock) undoes
    the 32-bit wrap of ``time_usec``.
    """
    _expect(msg, "SERVO_OUTPUT_RAW")
    values = [int(getattr(msg, f"servo{i}_raw")) for i in range(1, 17)]
    if n_outputs is None:
        while values and values[-1] == 0:
            values.pop()
    else:
        values = values[: _int_in(n_outputs, 0, 16, "n_outputs")]
    t_us = int(msg.time_usec)
    if reference_us is not None:
        t_us = unwrap_u32_us(t_us, reference_us)
    return MotorOutputs(t_us=t_us, pwm_us=tuple(values), port=int(msg.port))


# ------------------------------------------------------------------------------------------
# HEARTBEAT, SYS_STATUS, EXTENDED_SYS_STATE, TIMESYNC


def heartbeat_to_msg(rec: Heartbeat) -> mavlink2.MAVLink_heartbeat_message:
    """Heartbeat → HEARTBEAT.

    A vehicle announces MAV_AUTOPILOT_GENERIC with CUSTOM_MODE_ENABLED plus SAFETY_ARMED
    when armed; its `flight_mode` (`FLIGHT_MODES`) sets custom_mode and the standard
    STABILIZE/GUIDED flags. A GCS announces MAV_AUTOPILOT_INVALID, as QGroundControl and
    MAVProxy do.
    """
    mav_type = _enum_value("MAV_TYPE", rec.vehicle_type)
    is_gcs = mav_type == mavlink2.MAV_TYPE_GCS
    base_mode = 0 if is_gcs else mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    custom_mode = rec.custom_mode
    if rec.flight_mode:
        try:
            custom_mode, flags = FLIGHT_MODES[rec.flight_mode]
        except KeyError:
            raise ValueError(f"{rec.flight_mode!r} is not a flight mode; known: "
                             f"{sorted(FLIGHT_MODES)}") from None
        base_mode |= flags
    if rec.armed:
        base_mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink2.MAVLink_heartbeat_message(
        type=mav_type,
        autopilot=mavlink2.MAV_AUTOPILOT_INVALID if is_gcs else mavlink2.MAV_AUTOPILOT_GENERIC,
        base_mode=base_mode,
        custom_mode=_int_in(custom_mode, 0, _U32 - 1, "custom_mode"),
        system_status=_enum_value("MAV_STATE", rec.state),
        mavlink_version=3,
    )


def msg_to_heartbeat(msg: Message) -> Heartbeat:
    """HEARTBEAT → Heartbeat (armed from the SAFETY_ARMED flag; `flight_mode` named from
    `FLIGHT_MODES` when CUSTOM_MODE_ENABLED is set and the number is one of ours, else "")."""
    _expect(msg, "HEARTBEAT")
    custom = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    return Heartbeat(
        vehicle_type=_enum_name("MAV_TYPE", msg.type),
        armed=bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
        state=_enum_name("MAV_STATE", msg.system_status),
        custom_mode=int(msg.custom_mode),
        flight_mode=_FLIGHT_MODE_NAMES.get(int(msg.custom_mode), "") if custom else "",
    )


def system_status_to_msg(rec: SystemStatus) -> mavlink2.MAVLink_sys_status_message:
    """SystemStatus → SYS_STATUS (load in d%, mV, cA, %, drop rate in c%; None → "unknown")."""
    return mavlink2.MAVLink_sys_status_message(
        onboard_control_sensors_present=_int_in(rec.sensors_present, 0, _U32 - 1, "present"),
        onboard_control_sensors_enabled=_int_in(rec.sensors_enabled, 0, _U32 - 1, "enabled"),
        onboard_control_sensors_health=_int_in(rec.sensors_health, 0, _U32 - 1, "health"),
        load=_clamp_int(rec.load_fraction * 1000.0, 0, _U16_MAX),
        voltage_battery=(
            _U16_MAX if rec.voltage_v is None else _clamp_int(rec.voltage_v * 1e3, 0, 65534)
        ),
        current_battery=(
            -1 if rec.current_a is None else _clamp_int(rec.current_a * 100.0, -32768, 32767)
        ),
        battery_remaining=(
            -1
            if rec.battery_remaining_pct is None
            else _int_in(rec.battery_remaining_pct, 0, 100, "battery_remaining_pct")
        ),
        drop_rate_comm=_clamp_int(rec.drop_rate_comm * 10_000.0, 0, 10_000),
        errors_comm=_clamp_int(rec.errors_comm, 0, _U16_MAX),
        errors_count1=0,
        errors_count2=0,
        errors_count3=0,
        errors_count4=0,
    )


def msg_to_system_status(msg: Message) -> SystemStatus:
    """SYS_STATUS → SystemStatus (SI units; the "unknown" markers become None)."""
    _expect(msg, "SYS_STATUS")
    return SystemStatus(
        sensors_present=int(msg.onboard_control_sensors_present),
        sensors_enabled=int(msg.onboard_control_sensors_enabled),
        sensors_health=int(msg.onboard_control_sensors_health),
        load_fraction=msg.load / 1000.0,
        voltage_v=None if msg.voltage_battery == _U16_MAX else msg.voltage_battery / 1e3,
        current_a=None if msg.current_battery == -1 else msg.current_battery / 100.0,
        battery_remaining_pct=None if msg.battery_remaining == -1 else int(msg.battery_remaining),
        drop_rate_comm=msg.drop_rate_comm / 10_000.0,
        errors_comm=int(msg.errors_comm),
    )


def extended_sys_state_to_msg(
    rec: ExtendedSysState,
) -> mavlink2.MAVLink_extended_sys_state_message:
    """ExtendedSysState → EXTENDED_SYS_STATE."""
    return mavlink2.MAVLink_extended_sys_state_message(
        vtol_state=_enum_value("MAV_VTOL_STATE", rec.vtol_state),
        landed_state=_enum_value("MAV_LANDED_STATE", rec.landed_state),
    )


def msg_to_extended_sys_state(msg: Message) -> ExtendedSysState:
    """EXTENDED_SYS_STATE → ExtendedSysState."""
    _expect(msg, "EXTENDED_SYS_STATE")
    return ExtendedSysState(landed_state=_enum_name("MAV_LANDED_STATE", msg.landed_state),
                            vtol_state=_enum_name("MAV_VTOL_STATE", msg.vtol_state))


def timesync_to_msg(rec: TimeSync) -> mavlink2.MAVLink_timesync_message:
    """TimeSync (µs) → TIMESYNC (ns on the wire)."""
    return mavlink2.MAVLink_timesync_message(
        tc1=_int_in(rec.tc1_us * 1000, -_I64_MAX - 1, _I64_MAX, "tc1_us"),
        ts1=_int_in(rec.ts1_us * 1000, -_I64_MAX - 1, _I64_MAX, "ts1_us"),
    )


def msg_to_timesync(msg: Message) -> TimeSync:
    """TIMESYNC → TimeSync (ns floored to µs)."""
    _expect(msg, "TIMESYNC")
    return TimeSync(tc1_us=int(msg.tc1) // 1000, ts1_us=int(msg.ts1) // 1000)


def timesync_request(now_us: int) -> TimeSync:
    """The request a node sends to measure its offset to a peer: tc1 = 0, ts1 = now."""
    return TimeSync(tc1_us=0, ts1_us=now_us)


def timesync_reply(request: TimeSync, now_us: int) -> TimeSync | None:
    """The answer to a request (tc1 = our time, ts1 echoed); None if it is not a request."""
    if request.tc1_us != 0:
        return None
    return TimeSync(tc1_us=now_us, ts1_us=request.ts1_us)


def timesync_offset(reply: TimeSync, now_us: int) -> tuple[int, int]:
    """(peer − local clock offset, round-trip time) in µs from a reply received at `now_us`.

    Assumes a symmetric path: the peer's stamp is compared with the midpoint of our send
    and receive times.
    """
    rtt = now_us - reply.ts1_us
    return reply.tc1_us - (reply.ts1_us + now_us) // 2, rtt


# ------------------------------------------------------------------------------------------
# COMMAND_LONG / COMMAND_ACK


def command_long_to_msg(rec: CommandLong) -> mavlink2.MAVLink_command_long_message:
    """CommandLong → COMMAND_LONG."""
    if len(rec.params) != 7:
        raise ValueError(f"COMMAND_LONG needs 7 params, got {len(rec.params)}")
    return mavlink2.MAVLink_command_long_message(
        _int_in(rec.target_system, 0, 255, "target_system"),
        _int_in(rec.target_component, 0, 255, "target_component"),
        _int_in(rec.command, 0, _U16_MAX, "command"),
        _int_in(rec.confirmation, 0, 255, "confirmation"),
        *(float(p) for p in rec.params),
    )


def msg_to_command_long(msg: Message) -> CommandLong:
    """COMMAND_LONG → CommandLong, with the sender's ids (who to acknowledge) from the header."""
    _expect(msg, "COMMAND_LONG")
    params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
    return CommandLong(
        target_system=int(msg.target_system),
        target_component=int(msg.target_component),
        command=int(msg.command),
        params=params,  # type: ignore[arg-type]
        confirmation=int(msg.confirmation),
        source_system=msg.get_srcSystem(),
        source_component=msg.get_srcComponent(),
    )


def arm_disarm_command(
    target_system: int, target_component: int = 1, *, arm: bool, force: bool = False
) -> CommandLong:
    """MAV_CMD_COMPONENT_ARM_DISARM: param1 = 1 arms, 0 disarms; `force` skips checks."""
    params = (1.0 if arm else 0.0, ARM_FORCE_MAGIC if force else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return CommandLong(target_system, target_component, MAV_CMD_COMPONENT_ARM_DISARM, params)


def land_command(target_system: int, target_component: int = 1) -> CommandLong:
    """MAV_CMD_NAV_LAND where the vehicle is: yaw NaN keeps the current heading mode."""
    params = (0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0)
    return CommandLong(target_system, target_component, MAV_CMD_NAV_LAND, params)


def command_action(cmd: CommandLong) -> str:
    """What a command asks for: ``"arm"``, ``"disarm"``, ``"land"``, else its MAV_CMD name."""
    if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM:
        return "arm" if cmd.params[0] >= 0.5 else "disarm"
    if cmd.command == MAV_CMD_NAV_LAND:
        return "land"
    return command_name(cmd.command)


def command_ack_for(cmd: CommandLong, result: str, progress: int = 0) -> CommandAck:
    """The COMMAND_ACK answering `cmd`, addressed to whoever sent it."""
    _enum_value("MAV_RESULT", result)
    return CommandAck(
        command=cmd.command,
        result=result.lower(),
        progress=progress,
        target_system=cmd.source_system,
        target_component=cmd.source_component,
    )


def command_ack_to_msg(rec: CommandAck) -> mavlink2.MAVLink_command_ack_message:
    """CommandAck → COMMAND_ACK."""
    return mavlink2.MAVLink_command_ack_message(
        command=_int_in(rec.command, 0, _U16_MAX, "command"),
        result=_enum_value("MAV_RESULT", rec.result),
        progress=_int_in(rec.progress, 0, 255, "progress"),
        result_param2=_int_in(rec.result_param2, -(1 << 31), (1 << 31) - 1, "result_param2"),
        target_system=_int_in(rec.target_system, 0, 255, "target_system"),
        target_component=_int_in(rec.target_component, 0, 255, "target_component"),
    )


def msg_to_command_ack(msg: Message) -> CommandAck:
    """COMMAND_ACK → CommandAck."""
    _expect(msg, "COMMAND_ACK")
    return CommandAck(
        command=int(msg.command),
        result=_enum_name("MAV_RESULT", msg.result),
        progress=int(msg.progress),
        result_param2=int(msg.result_param2),
        target_system=int(msg.target_system),
        target_component=int(msg.target_component),
    )


# ------------------------------------------------------------------------------------------
# PARAM_* (REAL32 parameters with ≤ 16-character names)


def _param_id(name: str, *, allow_empty: bool = False) -> bytes:
    if not isinstance(name, str):
        raise ValueError(f"parameter name must be a str, got {name!r}")
    if not name and not allow_empty:
        raise ValueError("parameter name is empty")
    if len(name) > PARAM_ID_LEN:
        raise ValueError(f"parameter name {name!r} is longer than {PARAM_ID_LEN} characters")
    if not name.isascii() or "\x00" in name:
        raise ValueError(f"parameter name {name!r} must be printable ASCII")
    return name.encode("ascii")


def param_value_to_msg(rec: ParamValue) -> mavlink2.MAVLink_param_value_message:
    """ParamValue → PARAM_VALUE (MAV_PARAM_TYPE_REAL32)."""
    return mavlink2.MAVLink_param_value_message(
        param_id=_param_id(rec.name),
        param_value=float(rec.value),
        param_type=mavlink2.MAV_PARAM_TYPE_REAL32,
        param_count=_int_in(rec.count, 0, _U16_MAX, "count"),
        param_index=_int_in(rec.index, 0, _U16_MAX, "index"),
    )


def msg_to_param_value(msg: Message) -> ParamValue:
    """PARAM_VALUE → ParamValue. Non-REAL32 types are read as the float the field holds."""
    _expect(msg, "PARAM_VALUE")
    return ParamValue(
        name=msg.param_id,
        value=float(msg.param_value),
        index=int(msg.param_index),
        count=int(msg.param_count),
    )


def param_set_to_msg(rec: ParamSet) -> mavlink2.MAVLink_param_set_message:
    """ParamSet → PARAM_SET (MAV_PARAM_TYPE_REAL32)."""
    return mavlink2.MAVLink_param_set_message(
        target_system=_int_in(rec.target_system, 0, 255, "target_system"),
        target_component=_int_in(rec.target_component, 0, 255, "target_component"),
        param_id=_param_id(rec.name),
        param_value=float(rec.value),
        param_type=mavlink2.MAV_PARAM_TYPE_REAL32,
    )


def msg_to_param_set(msg: Message) -> ParamSet:
    """PARAM_SET → ParamSet."""
    _expect(msg, "PARAM_SET")
    return ParamSet(
        target_system=int(msg.target_system),
        target_component=int(msg.target_component),
        name=msg.param_id,
        value=float(msg.param_value),
    )


def param_request_list_to_msg(
    rec: ParamRequestList,
) -> mavlink2.MAVLink_param_request_list_message:
    """ParamRequestList → PARAM_REQUEST_LIST."""
    return mavlink2.MAVLink_param_request_list_message(
        _int_in(rec.target_system, 0, 255, "target_system"),
        _int_in(rec.target_component, 0, 255, "target_component"),
    )


def msg_to_param_request_list(msg: Message) -> ParamRequestList:
    """PARAM_REQUEST_LIST → ParamRequestList."""
    _expect(msg, "PARAM_REQUEST_LIST")
    return ParamRequestList(int(msg.target_system), int(msg.target_component))


def param_request_read_to_msg(
    rec: ParamRequestRead,
) -> mavlink2.MAVLink_param_request_read_message:
    """ParamRequestRead → PARAM_REQUEST_READ (index −1 means "look up by name")."""
    if rec.index < 0 and not rec.name:
        raise ValueError("PARAM_REQUEST_READ needs a name or an index ≥ 0")
    return mavlink2.MAVLink_param_request_read_message(
        target_system=_int_in(rec.target_system, 0, 255, "target_system"),
        target_component=_int_in(rec.target_component, 0, 255, "target_component"),
        param_id=_param_id(rec.name, allow_empty=True),
        param_index=_int_in(rec.index, -1, 32767, "index"),
    )


def msg_to_param_request_read(msg: Message) -> ParamRequestRead:
    """PARAM_REQUEST_READ → ParamRequestRead."""
    _expect(msg, "PARAM_REQUEST_READ")
    return ParamRequestRead(
        target_system=int(msg.target_system),
        target_component=int(msg.target_component),
        name=msg.param_id,
        index=int(msg.param_index),
    )


# ------------------------------------------------------------------------------------------
# STATUSTEXT (with the chunking of texts longer than 50 characters)


def _text_bytes(text: str) -> bytes:
    return text.encode("ascii", errors="replace").replace(b"\x00", b"?")


def status_text_to_msgs(
    rec: StatusText, chunk_id: int = 1
) -> list[mavlink2.MAVLink_statustext_message]:
    """StatusText → one STATUSTEXT, or several chunks sharing ``id = chunk_id`` if > 50 chars.

    Non-ASCII characters become '?'. Per the spec a chunked text ends with a chunk shorter
    than 50 characters (an empty one if the length is a multiple of 50).
    """
    severity = _enum_value("MAV_SEVERITY", rec.severity)
    data = _text_bytes(rec.text)
    if len(data) <= STATUSTEXT_LEN:
        return [mavlink2.MAVLink_statustext_message(severity, data, 0, 0)]
    chunk_id = _int_in(chunk_id, 1, _U16_MAX, "chunk_id")
    pieces = [data[i : i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    if len(pieces[-1]) == STATUSTEXT_LEN:
        pieces.append(b"")
    if len(pieces) > 256:
        raise ValueError(f"status text of {len(data)} characters needs more than 256 chunks")
    return [
        mavlink2.MAVLink_statustext_message(severity, piece, chunk_id, seq)
        for seq, piece in enumerate(pieces)
    ]


def status_text_to_msg(rec: StatusText) -> mavlink2.MAVLink_statustext_message:
    """StatusText of at most 50 characters → STATUSTEXT (ValueError if longer)."""
    msgs = status_text_to_msgs(rec)
    if len(msgs) != 1:
        raise ValueError(f"text of {len(rec.text)} characters needs chunking: use *_to_msgs")
    return msgs[0]


def msg_to_status_text(msg: Message) -> StatusText:
    """STATUSTEXT → StatusText of this message's text alone (one chunk of a long text)."""
    _expect(msg, "STATUSTEXT")
    return StatusText(severity=_enum_name("MAV_SEVERITY", msg.severity), text=msg.text)


class StatusTextAssembler:
    """Rebuilds chunked STATUSTEXTs: `feed` returns a StatusText once the text is complete.

    Chunks are keyed by (sender system, component, id); a missing chunk is left out of the
    joined text. At most `max_pending` unfinished texts are kept (the oldest is dropped).
    """

    def __init__(self, max_pending: int = 16) -> None:
        self.max_pending = max_pending
        self._pending: dict[tuple[int, int, int], dict[int, str]] = {}

    def feed(self, msg: Message) -> StatusText | None:
        """Add one STATUSTEXT; the whole text when it is complete, else None."""
        rec = msg_to_status_text(msg)
        text_id = int(getattr(msg, "id", 0))
        if text_id == 0:
            return rec
        key = (msg.get_srcSystem(), msg.get_srcComponent(), text_id)
        chunks = self._pending.setdefault(key, {})
        chunks[int(getattr(msg, "chunk_seq", 0))] = rec.text
        if len(rec.text) < STATUSTEXT_LEN:
            del self._pending[key]
            return StatusText(rec.severity, "".join(chunks[k] for k in sorted(chunks)))
        while len(self._pending) > self.max_pending:
            del self._pending[next(iter(self._pending))]
        return None


# ------------------------------------------------------------------------------------------
# HIL_STATE_QUATERNION (simulator truth port)


@dataclass(frozen=True)
class GeoOrigin:
    """Where the scenario origin sits on Earth, for HIL_STATE_QUATERNION's lat/lon/alt."""

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0


def truth_to_msg(
    rec: VehicleTruth, origin: GeoOrigin = GeoOrigin()
) -> mavlink2.MAVLink_hil_state_quaternion_message:
    """VehicleTruth → HIL_STATE_QUATERNION, for the truth port only.

    Position becomes lat/lon (degE7) by a flat-earth offset from `origin` and alt (mm);
    the message's resolution is ~1.1 cm horizontally, 1 mm vertically, 1 cm/s and 1 mG.
    The quaternion is re-expressed NED/FRD through the Euler mapping of `protocol.frames`.
    """
    north, east, down = paper_to_ned(_vec3(rec.position_m))
    lat = origin.lat_deg + math.degrees(north / EARTH_RADIUS_M)
    lon = origin.lon_deg + math.degrees(
        east / (EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg)))
    )
    psi, theta, phi = quat_to_euler_zyx(rec.quaternion)
    roll, pitch, yaw = paper_euler_to_mavlink(psi, theta, phi)
    q_ned = euler_zyx_to_quat(yaw, pitch, roll)
    p, q, r = paper_to_ned(_vec3(rec.body_rate_rad_s))
    vn, ve, vd = paper_to_ned(_vec3(rec.velocity_m_s))
    ax, ay, az = paper_to_ned(_vec3(rec.specific_force_m_s2))
    speed_cm_s = math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0
    to_mg = 1000.0 / STANDARD_GRAVITY
    return mavlink2.MAVLink_hil_state_quaternion_message(
        time_usec=_usec(rec.t_us),
        attitude_quaternion=list(q_ned),
        rollspeed=p,
        pitchspeed=q,
        yawspeed=r,
        lat=_clamp_int(lat * 1e7, -(1 << 31), (1 << 31) - 1),
        lon=_clamp_int(lon * 1e7, -(1 << 31), (1 << 31) - 1),
        alt=_clamp_int((origin.alt_m - down) * 1000.0, -(1 << 31), (1 << 31) - 1),
        vx=_clamp_int(vn * 100.0, -32768, 32767),
        vy=_clamp_int(ve * 100.0, -32768, 32767),
        vz=_clamp_int(vd * 100.0, -32768, 32767),
        ind_airspeed=_clamp_int(speed_cm_s, 0, _U16_MAX),
        true_airspeed=_clamp_int(speed_cm_s, 0, _U16_MAX),
        xacc=_clamp_int(ax * to_mg, -32768, 32767),
        yacc=_clamp_int(ay * to_mg, -32768, 32767),
        zacc=_clamp_int(az * to_mg, -32768, 32767),
    )


def msg_to_truth(msg: Message, origin: GeoOrigin = GeoOrigin()) -> VehicleTruth:
    """HIL_STATE_QUATERNION → VehicleTruth (paper frames, relative to `origin`)."""
    _expect(msg, "HIL_STATE_QUATERNION")
    north = math.radians(msg.lat * 1e-7 - origin.lat_deg) * EARTH_RADIUS_M
    east = (
        math.radians(msg.lon * 1e-7 - origin.lon_deg)
        * EARTH_RADIUS_M
        * math.cos(math.radians(origin.lat_deg))
    )
    down = origin.alt_m - msg.alt / 1000.0
    yaw, pitch, roll = quat_to_euler_zyx(tuple(msg.attitude_quaternion))
    psi, theta, phi = mavlink_euler_to_paper(roll, pitch, yaw)
    from_mg = STANDARD_GRAVITY / 1000.0
    return VehicleTruth(
        t_us=int(msg.time_usec),
        position_m=ned_to_paper((north, east, down)),
        velocity_m_s=ned_to_paper((msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)),
        quaternion=euler_zyx_to_quat(psi, theta, phi),
        body_rate_rad_s=ned_to_paper((msg.rollspeed, msg.pitchspeed, msg.yawspeed)),
        specific_force_m_s2=ned_to_paper(
            (msg.xacc * from_mg, msg.yacc * from_mg, msg.zacc * from_mg)
        ),
    )


# ------------------------------------------------------------------------------------------
# Dispatch by type

_TO_MSG = {
    PositionMeasurement: vision_position_to_msg,
    TargetSighting: target_sighting_to_msg,
    AttitudeEstimate: attitude_to_msg,
    ImuSample: imu_to_msg,
    LocalPosition: local_position_to_msg,
    MotorOutputs: motor_outputs_to_msg,
    Heartbeat: heartbeat_to_msg,
    SystemStatus: system_status_to_msg,
    ExtendedSysState: extended_sys_state_to_msg,
    TimeSync: timesync_to_msg,
    CommandLong: command_long_to_msg,
    CommandAck: command_ack_to_msg,
    ParamValue: param_value_to_msg,
    ParamSet: param_set_to_msg,
    ParamRequestList: param_request_list_to_msg,
    ParamRequestRead: param_request_read_to_msg,
    StatusText: status_text_to_msg,
    VehicleTruth: truth_to_msg,
}

_FROM_MSG = {
    "VISION_POSITION_ESTIMATE": msg_to_vision_position,
    "LANDING_TARGET": msg_to_target_sighting,
    "ATTITUDE": msg_to_attitude,
    "HIGHRES_IMU": msg_to_imu,
    "LOCAL_POSITION_NED": msg_to_local_position,
    "SERVO_OUTPUT_RAW": msg_to_motor_outputs,
    "HEARTBEAT": msg_to_heartbeat,
    "SYS_STATUS": msg_to_system_status,
    "EXTENDED_SYS_STATE": msg_to_extended_sys_state,
    "TIMESYNC": msg_to_timesync,
    "COMMAND_LONG": msg_to_command_long,
    "COMMAND_ACK": msg_to_command_ack,
    "PARAM_VALUE": msg_to_param_value,
    "PARAM_SET": msg_to_param_set,
    "PARAM_REQUEST_LIST": msg_to_param_request_list,
    "PARAM_REQUEST_READ": msg_to_param_request_read,
    "STATUSTEXT": msg_to_status_text,
    "HIL_STATE_QUATERNION": msg_to_truth,
}

MAPPED_MESSAGE_TYPES = frozenset(_FROM_MSG)


def record_to_msg(rec: object) -> Message:
    """Any mapped record → its message, with each mapper's defaults (TypeError if unmapped)."""
    try:
        fn = _TO_MSG[type(rec)]
    except KeyError:
        raise TypeError(f"no MAVLink mapping for {type(rec).__name__}") from None
    return fn(rec)  # type: ignore[operator]


def msg_to_record(msg: Message) -> object | None:
    """A received message → its record with each mapper's defaults; None if unmapped."""
    fn = _FROM_MSG.get(msg.get_type())
    return None if fn is None else fn(msg)  # type: ignore[operator]
