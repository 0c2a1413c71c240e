"""MCU1's program (`firmware_sim.mcu1.program.Mcu1`) on its own, no session: IMU frames in as
the serial line delivers them (bytes, `imu_frame`), CAN frames in (`can_frames`), and the PWM
it sets and the frames it sends checked against values worked out here by hand from the
paper's laws — the attitude sPD (57)–(59) with the linearising torque (48), the altitude law
(69) — and the four-rotor geometry of section V (M1 front, M2 right, M3 rear, M4 left).

The hand mixer: main rotor i at r_i = l_c·(front, right, rear, left) thrusting along body +z
gives τ = r × f, so τ_x = l_c (f4 − f2), τ_y = l_c (f3 − f1), and the reaction torques
τ_z = k (f1 − f2 + f3 − f4) (k = k_r/k_f, yaw signs + − + −); F_z = f1 + f2 + f3 + f4. Solved:
f1 = F/4 − τ_y/(2 l_c) + τ_z/(4k), f2 = F/4 − τ_x/(2 l_c) − τ_z/(4k),
f3 = F/4 + τ_y/(2 l_c) + τ_z/(4k), f4 = F/4 + τ_x/(2 l_c) − τ_z/(4k);
PWM = 1000 + round(1000·√(f / f_max)) (ω linear in PWM, f = k ω²).
"""

from __future__ import annotations

import binascii
import math
import struct

import can
import pytest

from firmware_sim import can_frames
from firmware_sim.config import ControlGains, FailsafeParams, Mcu1Params
from firmware_sim.imu_frame import ImuScales
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.vehicle.params import G, RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import motor_maps, wrench_matrix

VEHICLE = VehicleParams()
ROTORS = RotorParams()
SCALES = ImuScales()
PERIOD_US = 20_000  # 50 Hz
Z_D = 1.0
FIELD = (0.2, 0.0, -0.4)  # gauss, scenario frame: horizontal part along +x (field yaw 0)


class Rig:
    """An Mcu1 with its outputs recorded."""

    def __init__(self, *, z_d: float = Z_D, psi_d: float = 0.0,
                 failsafe: FailsafeParams | None = None, remix: bool = True) -> None:
        self.pwm: dict[int, int] = {}
        self.pwm_calls: list[tuple[int, int]] = []
        self.can: list[tuple[int, can.Message]] = []
        self.events: list[tuple[str, str, float | None]] = []
        self.mcu = Mcu1(Mcu1Params(remix_on_lateral=remix), ControlGains(), VEHICLE,
                        MainRotorMixer(wrench_matrix(VEHICLE, ROTORS), motor_maps(ROTORS)),
                        SCALES, self._set_pwm, lambda t, m: self.can.append((t, m)),
                        (0.0, 0.0, z_d), psi_d, 0.0, failsafe=failsafe,
                        on_event=lambda c, a, lat=None: self.events.append((c, a, lat)))

    def _set_pwm(self, motor: int, pulse: int) -> None:
        self.pwm[motor] = pulse
        self.pwm_calls.append((motor, pulse))

    def motors(self) -> list[int]:
        return [self.pwm[i] for i in range(4)]


# -- the bytes on the serial line, built here from imu_frame's documented layout -------------
def _counts(v: float, lsb: float) -> int:
    return max(-32768, min(32767, int(round(v / lsb))))


def imu_bytes(t_us: int, theta: float = 0.0, gyro=(0.0, 0.0, 0.0)) -> bytes:
    """The 26-byte frame of an aircraft pitched by θ (no roll, yaw 0), at rest: specific force
    Rᵀ(0, 0, g) = g(−sin θ, 0, cos θ), field Rᵀ m = (cos θ m_x − sin θ m_z, m_y,
    sin θ m_x + cos θ m_z)."""
    accel = (-G * math.sin(theta), 0.0, G * math.cos(theta))
    mx, my, mz = FIELD
    mag = (math.cos(theta) * mx - math.sin(theta) * mz, my,
           math.sin(theta) * mx + math.cos(theta) * mz)
    vals = [_counts(v, SCALES.gyro_lsb) for v in gyro]
    vals += [_counts(v, SCALES.accel_lsb) for v in accel]
    vals += [_counts(v, SCALES.mag_lsb) for v in mag]
    body = struct.pack("<2sI9h", b"\xa5\x5a", t_us & 0xFFFFFFFF, *vals)
    return body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


def quantised_pitch(theta: float) -> float:
    """The pitch MCU1 reads from one frame: atan2(−a_x, a_z) of the int16 counts."""
    ax = _counts(-G * math.sin(theta), SCALES.accel_lsb) * SCALES.accel_lsb
    az = _counts(G * math.cos(theta), SCALES.accel_lsb) * SCALES.accel_lsb
    return math.atan2(-ax, az)


def _R(psi: float, theta: float, phi: float) -> list[list[float]]:
    """Body → scenario rotation of eq. (24) (Z–Y–X), written out."""
    cps, sps, cth, sth, cph, sph = (math.cos(psi), math.sin(psi), math.cos(theta),
                                    math.sin(theta), math.cos(phi), math.sin(phi))
    return [[cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
            [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
            [-sth, cth * sph, cth * cph]]


def _body(euler: tuple[float, float, float], v: tuple[float, float, float]
          ) -> tuple[float, ...]:
    R = _R(*euler)
    return tuple(sum(R[i][j] * v[i] for i in range(3)) for j in range(3))  # Rᵀ v


def imu_bytes_at(t_us: int, euler: tuple[float, float, float]) -> bytes:
    """The frame of an aircraft at rest at (ψ, θ, φ): f = Rᵀ(0, 0, g), m = Rᵀ m_I."""
    vals = [0, 0, 0] + [_counts(v, SCALES.accel_lsb) for v in _body(euler, (0.0, 0.0, G))]
    vals += [_counts(v, SCALES.mag_lsb) for v in _body(euler, FIELD)]
    body = struct.pack("<2sI9h", b"\xa5\x5a", t_us & 0xFFFFFFFF, *vals)
    return body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


def read_attitude(euler: tuple[float, float, float]) -> tuple[float, float, float]:
    """What one such frame says, from its int16 counts: θ = atan2(−f_x, √(f_y² + f_z²)),
    φ = atan2(f_y, f_z), and ψ from the field de-rotated by that tilt,
    h_x = cθ m_x + sθ sφ m_y + sθ cφ m_z, h_y = cφ m_y − sφ m_z, ψ = atan2(−h_y, h_x)."""
    fx, fy, fz = (_counts(v, SCALES.accel_lsb) * SCALES.accel_lsb
                  for v in _body(euler, (0.0, 0.0, G)))
    mx, my, mz = (_counts(v, SCALES.mag_lsb) * SCALES.mag_lsb for v in _body(euler, FIELD))
    th, ph = math.atan2(-fx, math.hypot(fy, fz)), math.atan2(fy, fz)
    hx = math.cos(th) * mx + math.sin(th) * math.sin(ph) * my + math.sin(th) * math.cos(ph) * mz
    hy = math.cos(ph) * my - math.sin(ph) * mz
    return math.atan2(-hy, hx), th, ph


def hand_pwm(fz: float, tau: tuple[float, float, float],
             lateral_wrench: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
             ) -> list[int]:
    """Main-rotor PWM by the hand mixer of the module notes, after removing the lateral
    rotors' (F_z, τ_x, τ_y, τ_z)."""
    lc, k, fmax = VEHICLE.arm_length_m, ROTORS.main_torque_ratio_m, ROTORS.main_max_thrust_n
    F = fz - lateral_wrench[0]
    tx, ty, tz = (tau[i] - lateral_wrench[i + 1] for i in range(3))
    f = (F / 4 - ty / (2 * lc) + tz / (4 * k), F / 4 - tx / (2 * lc) - tz / (4 * k),
         F / 4 + ty / (2 * lc) + tz / (4 * k), F / 4 + tx / (2 * lc) - tz / (4 * k))
    return [1000 + int(round(1000 * math.sqrt(min(max(fi, 0.0), fmax) / fmax))) for fi in f]


def hover_thrust_69(z: float, vz: float, z_d: float = Z_D) -> float:
    """(69) with Table II's σ_b = 250 (not reached here) and no trim yet:
    u = −m (b5 ż + b6 (z − z_d)) + m g + k_dz ż."""
    m = VEHICLE.mass_kg
    return -m * (3.1 * vz + 1.8 * (z - z_d)) + m * G + VEHICLE.drag_n_per_m_s[2] * vz


def start(rig: Rig, t_us: int = 1_000_000, theta: float = 0.0, z: float = 0.875,
          vz: float = 0.0) -> int:
    """One IMU frame and MCU2's altitude (z, ż) received just before a loop release at
    `t_us`; returns the release time."""
    rig.mcu.on_imu_bytes(t_us - 3000, imu_bytes(t_us - 3000, theta))
    rig.mcu.on_can(t_us - 1000, can_frames.altitude_frame(z, vz))
    return t_us


# -- the laws ---------------------------------------------------------------------------------
def test_level_at_rest_the_altitude_law_69_sets_the_collective_and_the_vertical_frame() -> None:
    rig = Rig()
    t = start(rig, z=0.875, vz=0.0)  # 12.5 cm below z_d = 1 m (0.875: exact in float32)
    rig.mcu.attitude_loop(t)
    m = VEHICLE.mass_kg
    u = hover_thrust_69(0.875, 0.0)  # = m (g + 1.8·0.125) = m (g + 0.225)
    assert u == pytest.approx(m * (G + 0.225), rel=1e-12)
    # Level: tilt compensation 1, no torque; every main rotor takes u/4.
    assert rig.motors() == hand_pwm(u, (0.0, 0.0, 0.0))
    f = u / 4
    assert rig.motors() == [1000 + round(1000 * math.sqrt(f / 5.0))] * 4
    ids = [msg.arbitration_id for _, msg in rig.can]
    assert ids == [can_frames.ID_ATTITUDE, can_frames.ID_VERTICAL]
    psi, th, ph, seq = struct.unpack("<hhhH", bytes(rig.can[0][1].data))
    assert (psi, th, ph, seq) == (0, 0, 0, 1)
    (az,) = struct.unpack("<f4x", bytes(rig.can[1][1].data))
    assert az == pytest.approx(0.225, abs=1e-6)  # u/m − g − k_dz ż/m, ż = 0


def test_a_climb_rate_is_damped_by_b5_and_its_drag_compensated() -> None:
    rig = Rig()
    t = start(rig, z=1.0, vz=0.25)  # at z_d, climbing at 0.25 m/s
    rig.mcu.attitude_loop(t)
    m, kdz = VEHICLE.mass_kg, VEHICLE.drag_n_per_m_s[2]
    # The estimate is 1 ms old: MCU1 extrapolates z by ż·age (1 ms · 0.25 m/s = 0.25 mm).
    z_now = 1.0 + 0.25 * 1e-3
    u = -m * (3.1 * 0.25 + 1.8 * (z_now - 1.0)) + m * G + kdz * 0.25
    assert rig.motors() == hand_pwm(u, (0.0, 0.0, 0.0))
    (az,) = struct.unpack("<f4x", bytes(rig.can[1][1].data))
    assert az == pytest.approx(u / m - G - kdz * 0.25 / m, abs=1e-6)


def test_the_attitude_law_at_a_small_pitch_tilts_the_aircraft_back() -> None:
    theta0 = 0.05  # rad nose up, at rest (no rates)
    rig = Rig()
    t = start(rig, theta=theta0, z=1.0, vz=0.0)
    rig.mcu.attitude_loop(t)
    theta = quantised_pitch(theta0)
    assert theta == pytest.approx(theta0, abs=2e-4)
    # (58) under the "airframe" reading: a4 = 0.3 / (0.1 s)² = 30 s⁻²; σ_a = 150 not reached.
    tt = -30.0 * theta
    # (48) with ψ̇ = φ̇ = 0, φ = 0, Ω = 0: W_η τ̃ = (0, τ̃_θ, 0), no Coriolis or friction term.
    tau = (0.0, VEHICLE.inertia()[1] * tt, 0.0)
    fz = VEHICLE.mass_kg * G / (math.cos(theta) * 1.0)  # at z_d: u = m g, over cos θ cos φ
    assert rig.motors() == hand_pwm(fz, tau)
    m1, _, m3, _ = rig.motors()
    assert m1 > m3  # more thrust in front pitches the nose down
    assert rig.mcu.last_tilt_comp == pytest.approx(math.cos(theta), rel=1e-12)
    _, th, ph, _ = struct.unpack("<hhhH", bytes(rig.can[0][1].data))
    assert th == round(theta / 1e-4) and ph == 0  # the attitude frame, 1e-4 rad counts


@pytest.mark.parametrize("euler, psi_d", [
    ((0.0, 0.0, 0.04), 0.0),  # rolled 0.04 rad
    ((0.0, 0.0, 0.0), 0.1),  # level, 0.1 rad short of the yaw setpoint
    ((0.2, -0.03, 0.04), 0.25),  # all three at once: W_η couples them
])
def test_the_attitude_law_57_59_through_48_at_a_known_attitude(euler, psi_d) -> None:
    rig = Rig(psi_d=psi_d)
    t = 1_000_000
    rig.mcu.on_imu_bytes(t - 3000, imu_bytes_at(t - 3000, euler))
    rig.mcu.on_can(t - 1000, can_frames.altitude_frame(1.0, 0.0))
    rig.mcu.attitude_loop(t)
    psi, theta, phi = read_attitude(euler)
    assert (psi, theta, phi) == pytest.approx(euler, abs=1e-3)
    # (57)–(59) at rest: a2 = 1.5 s⁻² (yaw as printed), a4 = a6 = 30 s⁻² (airframe reading).
    t_psi, t_th, t_ph = -1.5 * (psi - psi_d), -30.0 * theta, -30.0 * phi
    # (48) at Ω = 0: τ = J ∘ W_η τ̃, W_η τ̃ = (τ̃_φ − sθ τ̃_ψ, cφ τ̃_θ + sφ cθ τ̃_ψ,
    # cθ cφ τ̃_ψ − sφ τ̃_θ).
    Jx, Jy, Jz = VEHICLE.inertia()
    tau = (Jx * (t_ph - math.sin(theta) * t_psi),
           Jy * (math.cos(phi) * t_th + math.sin(phi) * math.cos(theta) * t_psi),
           Jz * (math.cos(theta) * math.cos(phi) * t_psi - math.sin(phi) * t_th))
    fz = VEHICLE.mass_kg * G / (math.cos(theta) * math.cos(phi))
    assert rig.motors() == hand_pwm(fz, tau)
    # PWM's 1 µs steps (≈ 7 mN at hover) cannot resolve W_η's coupling terms (≈ 0.1 mN·m
    # here): the wrench the law handed the mixer, to rounding.
    got_fz, got_tau = rig.mcu._last_wrench
    assert got_fz == pytest.approx(fz, rel=1e-12)
    assert got_tau == pytest.approx(tau, rel=1e-9, abs=1e-15)
    assert rig.mcu.attitude_estimate().euler_rad == pytest.approx((psi, theta, phi),
                                                                  abs=1e-12)


def test_the_lateral_command_is_remixed_at_once_without_its_wrench() -> None:
    rig = Rig()
    t = start(rig, z=1.0, vz=0.0)
    rig.mcu.attitude_loop(t)
    before = rig.motors()
    rig.pwm_calls.clear()
    rig.mcu.on_can(t + 500, can_frames.lateral_frame(1.0, 0.0))  # u_x = 1 N: f5 = 1 N
    assert len(rig.pwm_calls) == 4  # remixed in the receive interrupt, no loop release
    # M5 at (l_a, 0, h) pushing +x: F_z += b (its wake on M1, eq. 36), τ_x += k_lat (reaction
    # torque, spin +), τ_y += h (thrust line above the centre) − b·l_c (the extra lift on M1).
    b, h, lc = VEHICLE.extra_lift_slope, VEHICLE.lateral_height_m, VEHICLE.arm_length_m
    lat = (b, ROTORS.lateral_torque_ratio_m, h - b * lc, 0.0)
    assert rig.motors() == hand_pwm(VEHICLE.mass_kg * G, (0.0, 0.0, 0.0), lat)
    assert rig.motors() != before
    assert rig.mcu.lateral.u_x == 1.0 and rig.mcu.lateral.u_y == 0.0


def test_without_remix_the_lateral_command_waits_for_the_next_release() -> None:
    rig = Rig(remix=False)
    t = start(rig, z=1.0)
    rig.mcu.attitude_loop(t)
    rig.pwm_calls.clear()
    rig.mcu.on_can(t + 500, can_frames.lateral_frame(1.0, 0.0))
    assert rig.pwm_calls == []


# -- arming -----------------------------------------------------------------------------------
def test_disarm_stops_the_motors_and_the_loop_and_rearm_resumes() -> None:
    rig = Rig()
    t = start(rig, z=1.0)
    rig.mcu.attitude_loop(t)
    rig.mcu.set_armed(False)
    assert rig.motors() == [ROTORS.pwm_min_us] * 4
    rig.pwm_calls.clear()
    rig.can.clear()
    rig.mcu.on_imu_bytes(t + 17_000, imu_bytes(t + 17_000))
    rig.mcu.attitude_loop(t + PERIOD_US)
    assert rig.pwm_calls == [] and rig.can == []  # disarmed: no PWM, no frames
    rig.mcu.set_armed(True)
    rig.mcu.on_can(t + 39_000, can_frames.altitude_frame(1.0, 0.0))
    rig.mcu.on_imu_bytes(t + 37_000, imu_bytes(t + 37_000))
    rig.mcu.attitude_loop(t + 2 * PERIOD_US)
    assert rig.motors() == hand_pwm(VEHICLE.mass_kg * G, (0.0, 0.0, 0.0))
    assert [m.arbitration_id for _, m in rig.can] == [can_frames.ID_ATTITUDE,
                                                      can_frames.ID_VERTICAL]


# -- what MCU1 refuses ------------------------------------------------------------------------
def _frame(fid: int, data: bytes, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=extended)


@pytest.mark.parametrize("msg, cause", [
    (_frame(can_frames.ID_LATERAL, struct.pack("<f", 1.0)), "bad_frame"),  # DLC 4
    (_frame(can_frames.ID_LATERAL, struct.pack("<ff", 1.0, 0.0), extended=True), "bad_frame"),
    (_frame(can_frames.ID_LATERAL, struct.pack("<ff", math.nan, 0.0)), "nan"),
    (_frame(can_frames.ID_LATERAL, struct.pack("<ff", 500.0, 0.0)), "out_of_range"),
    (_frame(0x7FF, bytes(8)), "unknown_id"),
    (can_frames.attitude_frame(0.1, 0.0, 0.0, 1), "wrong_target"),  # MCU1 → MCU2
    (can_frames.vertical_frame(0.5), "wrong_target"),
    (can_frames.failsafe_frame("disarm"), "wrong_target"),
])
def test_a_malformed_or_wrong_target_frame_is_counted_and_ignored(msg: can.Message,
                                                                  cause: str) -> None:
    rig = Rig()
    t = start(rig, z=1.0)
    rig.mcu.attitude_loop(t)
    before = rig.motors()
    rig.pwm_calls.clear()
    rig.mcu.on_can(t + 500, msg)
    assert rig.mcu.can_rejected == 1
    assert rig.mcu.can_causes == {cause: 1}
    assert rig.pwm_calls == []  # no remix
    assert rig.mcu.lateral.u_x == 0.0 and not rig.mcu.landing and rig.mcu.armed
    rig.mcu.on_imu_bytes(t + 17_000, imu_bytes(t + 17_000))
    rig.mcu.on_can(t + 19_000, can_frames.altitude_frame(1.0, 0.0))
    rig.mcu.attitude_loop(t + PERIOD_US)
    assert rig.motors() == before  # the next loop flies as if it never came


def test_a_corrupted_imu_frame_is_dropped_by_its_crc() -> None:
    rig = Rig()
    good = imu_bytes(10_000, 0.05)
    bad = bytearray(good)
    bad[8] ^= 0x40  # one bit of the gyro's x
    rig.mcu.on_imu_bytes(11_000, bytes(bad))
    assert rig.mcu.latest_imu is None and rig.mcu.decoder.crc_errors == 1
    rig.mcu.on_imu_bytes(12_000, good[:10])  # a frame split across two reads
    rig.mcu.on_imu_bytes(12_100, good[10:])
    assert rig.mcu.latest_imu is not None and rig.mcu.latest_imu.t_us == 10_000


# -- landing ----------------------------------------------------------------------------------
def test_failsafe_land_frame_lands_and_the_detector_disarms_on_a_fresh_ground_altitude(
) -> None:
    # z_d = 3 mm: one 20 ms step at the 0.3 m/s descent rate takes it below the ground.
    rig = Rig(z_d=0.003)
    t = start(rig, z=0.01)
    rig.mcu.attitude_loop(t)
    rig.mcu.on_can(t + 1000, can_frames.failsafe_frame("land"))  # MCU2: vision lost
    assert rig.mcu.landing and rig.mcu.armed
    rig.can.clear()
    rig.mcu.on_can(t + 19_000, can_frames.altitude_frame(0.01, 0.0))  # 1 cm: < 3 cm
    rig.mcu.on_imu_bytes(t + 17_000, imu_bytes(t + 17_000))
    rig.mcu.attitude_loop(t + PERIOD_US)
    assert rig.mcu.z_d == pytest.approx(0.003 - 0.3 * 0.02)
    assert not rig.mcu.armed and not rig.mcu.landing
    assert rig.motors() == [ROTORS.pwm_min_us] * 4
    assert [(m.arbitration_id, bytes(m.data)) for _, m in rig.can] == [
        (can_frames.ID_FAILSAFE_1TO2, bytes([2]) + bytes(7))]  # "disarm" to MCU2
    assert ("landed", "disarm", None) in rig.events


def test_the_land_timeout_disarms_3_s_after_the_setpoint_reached_the_ground() -> None:
    rig = Rig(z_d=0.003)
    t = start(rig, z=0.5)  # MCU2's last altitude: 0.5 m, stale 0.3 s later
    rig.mcu.attitude_loop(t)
    rig.mcu.land()
    # No more altitude (the target left the cameras' view): the detector's timeout alone.
    ground_at = t + PERIOD_US  # the first landing step puts z_d below 0
    k = 1
    while rig.mcu.armed and k < 400:
        now = t + k * PERIOD_US
        rig.mcu.on_imu_bytes(now - 3000, imu_bytes(now - 3000))
        rig.mcu.attitude_loop(now)
        k += 1
    disarmed_at = t + (k - 1) * PERIOD_US
    assert not rig.mcu.armed
    assert disarmed_at - ground_at == 3_000_000  # land_timeout_s, to the release
    assert rig.mcu.z_d == pytest.approx(-0.2)  # ramped on to −touchdown_push_m


def test_the_land_timeout_never_disarms_while_a_fresh_altitude_says_airborne() -> None:
    rig = Rig(z_d=0.003)
    t = start(rig, z=0.5)
    rig.mcu.attitude_loop(t)
    rig.mcu.land()
    for k in range(1, 250):  # 5 s, beyond the 3 s timeout
        now = t + k * PERIOD_US
        rig.mcu.on_imu_bytes(now - 3000, imu_bytes(now - 3000))
        rig.mcu.on_can(now - 1000, can_frames.altitude_frame(0.5, 0.0))  # still 0.5 m up
        rig.mcu.attitude_loop(now)
    assert rig.mcu.armed and rig.mcu.landing


# -- the IMU failsafe -------------------------------------------------------------------------
def test_imu_silence_fires_the_failsafe_after_the_configured_releases() -> None:
    fs = FailsafeParams(imu_stale_s=0.1)  # 0.1 s × 50 Hz = 5 releases without a frame
    rig = Rig(failsafe=fs)
    t = start(rig, z=1.0)
    rig.mcu.attitude_loop(t)  # the frame is new here
    for k in range(1, 5):  # releases 1..4 without a new frame: not yet
        rig.mcu.on_can(t + k * PERIOD_US - 1000, can_frames.altitude_frame(1.0, 0.0))
        rig.mcu.attitude_loop(t + k * PERIOD_US)
        assert rig.events == [] and not rig.mcu.landing
    rig.mcu.attitude_loop(t + 5 * PERIOD_US)  # the fifth: 100 ms of silence
    assert len(rig.events) == 1
    cause, action, age = rig.events[0]
    assert (cause, action) == ("imu_stale", "descend without attitude feedback")
    # Since the last valid frame arrived (3 ms before the first release).
    assert age == pytest.approx((5 * PERIOD_US + 3000) * 1e-6)
    assert rig.mcu.landing and rig.mcu.imu_fs.failed
    assert not rig.mcu.status(t + 5 * PERIOD_US).imu_ok
    # Latched: a frame later does not bring the attitude feedback back, nor a second event.
    rig.mcu.on_imu_bytes(t + 6 * PERIOD_US - 3000, imu_bytes(t + 6 * PERIOD_US - 3000))
    rig.mcu.attitude_loop(t + 6 * PERIOD_US)
    assert len(rig.events) == 1 and rig.mcu.imu_fs.failed


def test_an_implausible_imu_frame_never_reaches_the_filter() -> None:
    rig = Rig(failsafe=FailsafeParams(gyro_limit_dps=100.0))
    rig.mcu.on_imu_bytes(10_000, imu_bytes(9_000, gyro=(math.radians(150.0), 0.0, 0.0)))
    assert rig.mcu.latest_imu is None and rig.mcu.imu_fs.implausible == 1
    rig.mcu.on_imu_bytes(30_000, imu_bytes(29_000, gyro=(math.radians(50.0), 0.0, 0.0)))
    assert rig.mcu.latest_imu is not None and rig.mcu.latest_imu.t_us == 29_000
