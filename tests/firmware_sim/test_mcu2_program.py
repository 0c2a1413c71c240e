"""MCU2's program (`firmware_sim.mcu2.program.Mcu2`) on its own, no session: position fixes
and CAN frames in, the lateral rotors' PWM and the frames to MCU1 out, checked against values
worked out here by hand from the paper's laws:

- the position sPD (67)–(68) in the scenario frame, drag compensated:
  f_x = −m σ_b(b1 ẋ + b2 (x − x_d)) + k_dx ẋ, f_y likewise with b3, b4 (Table I: b1 = b3 = 2.3,
  b2 = b4 = 1.2; σ_b = 250 m/s² is never reached here);
- the body-force solve (51)–(52): the inertial horizontal force is R(ψ, θ, φ)·(u_x, u_y, u_z)
  with the main thrust u_z = m g / (cos θ cos φ), so (u_x, u_y) are chosen such that its first
  two rows give (f_x, f_y); at θ = φ = 0 this is the yaw rotation u_x = c f_x + s f_y,
  u_y = −s f_x + c f_y;
- the lateral split (27)–(28): u_x = f5 − f7, u_y = f8 − f6, each rotor pushing one way, and
  PWM = 1000 + round(1000·√(f / 2 N)).

On a first fix the filter starts at the fix with zero velocity, so the estimate MCU2 flies on
is the fix itself brought forward by the commands given since (none, unless MCU1 sent its
vertical command).
"""

from __future__ import annotations

import math
import struct

import can
import numpy as np
import pytest

from firmware_sim import can_frames
from firmware_sim.config import ControlGains, FailsafeParams, Mcu2Params
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.vehicle.params import G, RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import motor_maps
from protocol.records import PositionMeasurement, TargetSighting

VEHICLE = VehicleParams()
ROTORS = RotorParams()
M = VEHICLE.mass_kg
SETPOINT = (0.0, 0.0, 1.0)
FIX_AGE_US = 60_000  # exposure → arrival


class Rig:
    """An Mcu2 with its outputs recorded."""

    def __init__(self, params: Mcu2Params | None = None,
                 failsafe: FailsafeParams | None = None) -> None:
        self.pwm: dict[int, int] = {}
        self.can: list[tuple[int, can.Message]] = []
        self.events: list[tuple[str, str, float | None]] = []
        self.mcu = Mcu2(params or Mcu2Params(), ControlGains(), VEHICLE, motor_maps(ROTORS),
                        self.pwm.__setitem__, lambda t, m: self.can.append((t, m)), SETPOINT,
                        failsafe=failsafe,
                        on_event=lambda c, a, lat=None: self.events.append((c, a, lat)))

    def attitude(self, now_us: int, psi: float, theta: float = 0.0, phi: float = 0.0,
                 seq: int = 1) -> tuple[float, float, float]:
        """MCU1's attitude frame received; returns the angles as the frame carries them
        (int16 counts of 1e-4 rad)."""
        self.mcu.on_can(now_us, can_frames.attitude_frame(psi, theta, phi, seq))
        return tuple(round(a / 1e-4) * 1e-4 for a in (psi, theta, phi))  # type: ignore[return-value]

    def fix(self, now_us: int, position: tuple[float, float, float]) -> None:
        self.mcu.lateral_loop(now_us, PositionMeasurement(now_us - FIX_AGE_US, position))

    def frames(self, fid: int) -> list[bytes]:
        return [bytes(m.data) for _, m in self.can if m.arbitration_id == fid]

    def lateral_sent(self) -> tuple[float, float]:
        (data,) = self.frames(can_frames.ID_LATERAL)
        return struct.unpack("<ff", data)

    def motors(self) -> list[int]:
        return [self.pwm[i] for i in range(4, 8)]


def lateral_pwm(u_x: float, u_y: float) -> list[int]:
    """(27)–(28): M5 pushes +x, M7 −x, M8 +y, M6 −y; PWM by f = k ω², ω linear in PWM."""
    f = (max(u_x, 0.0), max(-u_y, 0.0), max(-u_x, 0.0), max(u_y, 0.0))  # f5, f6, f7, f8
    fmax = ROTORS.lateral_max_thrust_n
    return [1000 + int(round(1000 * math.sqrt(min(fi, fmax) / fmax))) for fi in f]


def R_eq24(psi: float, theta: float, phi: float) -> np.ndarray:
    """Body → scenario rotation of eq. (24), Z–Y–X, written out here."""
    cps, sps, cth, sth, cph, sph = (math.cos(psi), math.sin(psi), math.cos(theta),
                                    math.sin(theta), math.cos(phi), math.sin(phi))
    return np.array([[cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
                     [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
                     [-sth, cth * sph, cth * cph]])


def test_a_fix_gives_the_lateral_command_of_67_68_rotated_by_yaw() -> None:
    rig = Rig()
    now = 1_000_000
    psi, _, _ = rig.attitude(now - 10_000, 0.5)
    rig.fix(now, (0.1, -0.05, 0.9))
    # (67)–(68) at rest (ẋ = ẏ = 0): f = −m b2 (x − x_d), −m b4 (y − y_d).
    fx, fy = -M * 1.2 * 0.1, -M * 1.2 * -0.05
    u_x = math.cos(psi) * fx + math.sin(psi) * fy
    u_y = -math.sin(psi) * fx + math.cos(psi) * fy
    got = rig.lateral_sent()
    assert got == pytest.approx((u_x, u_y), abs=1e-6)  # float32 on the bus
    assert rig.motors() == lateral_pwm(u_x, u_y)
    assert rig.mcu.u == pytest.approx((u_x, u_y), abs=1e-12)
    # The filtered altitude for MCU1's (69): the fix's z, at rest.
    (alt,) = rig.frames(can_frames.ID_ALTITUDE)
    assert struct.unpack("<ff", alt) == pytest.approx((0.9, 0.0), abs=1e-6)
    # Frames in order: MCU1's acceleration estimate, the forces, then the altitude.
    assert [m.arbitration_id for _, m in rig.can] == [
        can_frames.ID_ACCELERATION, can_frames.ID_LATERAL, can_frames.ID_ALTITUDE]


def test_the_body_forces_solve_51_52_at_a_known_yaw_and_tilt() -> None:
    rig = Rig()
    now = 1_000_000
    psi, theta, phi = rig.attitude(now - 10_000, 0.3, 0.02, -0.01)
    rig.fix(now, (-0.2, 0.15, 1.0))
    fx, fy = -M * 1.2 * -0.2, -M * 1.2 * 0.15
    u_x, u_y = rig.lateral_sent()
    # Forward check of (51)–(52): R·(u_x, u_y, u_z) has the horizontal part (f_x, f_y).
    u_z = M * G / (math.cos(theta) * math.cos(phi))
    F = R_eq24(psi, theta, phi) @ np.array([u_x, u_y, u_z])
    assert F[0] == pytest.approx(fx, abs=2e-6)
    assert F[1] == pytest.approx(fy, abs=2e-6)
    assert rig.motors() == lateral_pwm(*rig.mcu.u)


def test_at_a_pure_pitch_and_no_error_it_cancels_the_main_thrusts_horizontal_part() -> None:
    rig = Rig()
    now = 1_000_000
    _, theta, _ = rig.attitude(now - 10_000, 0.0, 0.02)
    rig.fix(now, SETPOINT)
    # R = R_y(θ): F_x = cos θ u_x + sin θ u_z = 0 with u_z = m g / cos θ
    # → u_x = −m g sin θ / cos² θ ≈ −0.19 N (the paper's (64)–(65) would leave it out).
    u_x, u_y = rig.lateral_sent()
    assert u_x == pytest.approx(-M * G * math.sin(theta) / math.cos(theta) ** 2, abs=1e-6)
    assert u_y == pytest.approx(0.0, abs=1e-9)
    assert rig.motors() == lateral_pwm(u_x, 0.0)
    # Without the compensation: nothing to do at the setpoint.
    plain = Rig(Mcu2Params(compensate_tilt=False))
    plain.attitude(now - 10_000, 0.0, 0.02)
    plain.fix(now, SETPOINT)
    assert plain.lateral_sent() == (0.0, 0.0)


def test_a_large_error_saturates_the_lateral_rotor_and_mcu1_is_told_what_it_pushes() -> None:
    rig = Rig()
    now = 1_000_000
    rig.attitude(now - 10_000, 0.0)
    rig.fix(now, (2.0, 0.0, 1.0))  # f_x = −m·1.2·2 ≈ −2.35 N: beyond M7's 2 N
    assert rig.motors() == [1000, 1000, 2000, 1000]  # M7 full, the others off
    assert rig.lateral_sent() == (-2.0, 0.0)


def test_mcu1s_vertical_command_is_predicted_over_the_fixs_latency() -> None:
    rig = Rig(Mcu2Params(command_lag_us=40_000))
    rig.attitude(0, 0.0)
    rig.mcu.on_can(0, can_frames.vertical_frame(0.5))  # z̈ = 0.5 m/s² from 40 ms on
    now = 160_000
    rig.fix(now, (0.0, 0.0, 0.9))  # exposed at 100 ms: 60 ms of known acceleration since
    (alt,) = rig.frames(can_frames.ID_ALTITUDE)
    z, vz = struct.unpack("<ff", alt)
    assert z == pytest.approx(0.9 + 0.5 * 0.5 * 0.06**2, abs=1e-6)  # ½ a t²
    assert vz == pytest.approx(0.5 * 0.06, abs=1e-6)  # a t
    # The lateral law sees the filter's ẋ = ẏ = 0 still: nothing sideways.
    assert rig.lateral_sent() == (0.0, 0.0)


def test_a_sighting_becomes_a_position_through_mcu1s_attitude_at_the_exposure() -> None:
    rig = Rig(Mcu2Params(attitude_age_us=0))
    centre = rig.mcu.target_centre_m
    for k in range(10):  # MCU1's 50 Hz attitude frames, yaw 0.5 rad
        rig.attitude(k * 20_000, 0.5, seq=k)
    psi = round(0.5 / 1e-4) * 1e-4
    p_body = (0.3, 0.1, -0.5)
    meas = rig.mcu.lateral_loop(200_000, TargetSighting(150_000, p_body))
    # ξ = c − R_z(ψ) p_B
    c, s = math.cos(psi), math.sin(psi)
    want = (centre[0] - (c * 0.3 - s * 0.1), centre[1] - (s * 0.3 + c * 0.1), centre[2] + 0.5)
    assert meas is not None and meas.position_m == pytest.approx(want, abs=1e-12)
    # A sighting before the attitude history began has no attitude: counted, not used.
    assert rig.mcu.lateral_loop(210_000, TargetSighting(-5_000, p_body)) is None
    assert rig.mcu.sightings_without_attitude == 1 and rig.mcu.used_fixes == 1


def test_disarm_from_mcu1_stops_m5_m8_and_keeps_the_altitude_flowing() -> None:
    rig = Rig()
    now = 1_000_000
    rig.attitude(now - 10_000, 0.0)
    rig.fix(now, (0.1, 0.0, 1.0))
    assert rig.motors() != [1000] * 4
    rig.mcu.on_can(now + 1000, can_frames.failsafe_frame("disarm"))  # MCU1 landed
    assert not rig.mcu.armed and rig.motors() == [ROTORS.pwm_min_us] * 4
    rig.can.clear()
    rig.fix(now + 55_000, (0.1, 0.0, 0.2))
    assert rig.motors() == [ROTORS.pwm_min_us] * 4
    assert [m.arbitration_id for _, m in rig.can] == [can_frames.ID_ACCELERATION,
                                                      can_frames.ID_ALTITUDE]


def _frame(fid: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=False)


@pytest.mark.parametrize("msg, cause", [
    (_frame(can_frames.ID_ATTITUDE, bytes(6)), "bad_frame"),  # DLC 6
    (_frame(can_frames.ID_VERTICAL, struct.pack("<f4x", math.inf)), "nan"),
    (_frame(can_frames.ID_VERTICAL, struct.pack("<f4x", 500.0)), "out_of_range"),
    (_frame(can_frames.ID_FAILSAFE_1TO2, bytes([9]) + bytes(7)), "bad_frame"),
    (_frame(0x300, bytes(8)), "unknown_id"),
    (can_frames.lateral_frame(1.0, 0.0), "wrong_target"),  # MCU2 → MCU1 frames
    (can_frames.altitude_frame(1.0, 0.0), "wrong_target"),
    (can_frames.failsafe_frame("land"), "wrong_target"),
])
def test_a_malformed_or_wrong_target_frame_is_counted_and_changes_nothing(
        msg: can.Message, cause: str) -> None:
    rig = Rig()
    now = 1_000_000
    psi, _, _ = rig.attitude(now - 10_000, 0.5)
    rig.mcu.on_can(now - 5_000, msg)
    assert rig.mcu.can_rejected == 1 and rig.mcu.can_causes == {cause: 1}
    assert rig.mcu.euler == (psi, 0.0, 0.0) and rig.mcu.armed and rig.mcu.az_cmd == 0.0
    rig.fix(now, (0.1, 0.0, 1.0))
    fx = -M * 1.2 * 0.1
    assert rig.lateral_sent() == pytest.approx((math.cos(psi) * fx, -math.sin(psi) * fx),
                                               abs=1e-6)


def test_without_fixes_it_holds_then_asks_mcu1_to_land() -> None:
    rig = Rig(failsafe=FailsafeParams(vision_stale_s=0.5, vision_descend_s=5.0))
    now = 1_000_000
    rig.attitude(now - 10_000, 0.0)
    rig.fix(now, (0.1, 0.0, 1.0))
    rig.can.clear()
    t = now
    while not rig.events and t < now + 1_000_000:
        t += 20_000
        rig.mcu.watchdog(t)
    assert rig.events[0][:2] == ("vision_stale", "hold: trim and tilt compensation on M5-M8, "
                                 "attitude and altitude held")
    assert t - now == 500_000 and rig.events[0][2] == pytest.approx(0.5)
    # The hold: no trim learnt yet, level: zero force on M5..M8.
    assert rig.lateral_sent() == (0.0, 0.0) and rig.motors() == [1000] * 4
    rig.can.clear()
    while len(rig.events) < 2 and t < now + 6_000_000:
        t += 20_000
        rig.mcu.watchdog(t)
    assert rig.events[1][:2] == ("vision_lost", "descend") and t - now == 5_000_000
    assert bytes([1]) + bytes(7) in rig.frames(can_frames.ID_FAILSAFE_2TO1)  # "land"
