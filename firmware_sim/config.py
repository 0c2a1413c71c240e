"""The vehicle side's configuration sections: control gains, the two MCUs, the sensors, the
failsafes, the radio's downlink queue.

The vehicle's whole tree is `firmware_sim.vehicle_config.VehicleConfig`; the session's
(`tools/config.py`) adds the ground station's sections to it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from firmware_sim.mcu1.attitude_estimator import AttitudeEstimatorParams
from firmware_sim.vehicle.image_model import RenderOptions

# How the printed Table I/II numbers are read (docs/control_reading.md):
# "airframe" (default) — the saturations and the position/altitude gains as printed, in SI
#   (σ_a = 150 rad/s², σ_b = 250 m/s²: beyond the rotors' authority, ≈ 30 rad/s² in pitch and
#   roll and ≈ 2 m/s² sideways, so the rotors' own saturation is what acts); the pitch and
#   roll gains with their time in units of
#   `attitude_time_unit_s` (a3 → a3/T s⁻¹, a4 → a4/T² s⁻²): the printed damping ratios, at the
#   bandwidth a 1 kg airframe's inner loop needs; the yaw gains as printed (yaw is turned by
#   the rotors' reaction torque, ~15× weaker than the thrust differential that tilts the
#   aircraft, its disturbances are small and nothing depends on it being fast); and slow
#   integral action (trim) on every loop;
# "si_literal" — every number as printed, in SI (rad, m, s): an attitude loop with a 6 s pole
#   and σ's that never act, which a 2 mm centre-of-mass offset already tips over.
READINGS = ("airframe", "si_literal")


@dataclass(frozen=True)
class ControlGains:
    """Table I gains and Table II saturations as printed, and how they are read (`reading`).

    The programs use `attitude_law()` and `position_saturation()`, never the raw fields, so the
    reading is applied in one place; the MAVLink parameters hold the printed numbers.
    """

    a1: float = 3.2
    a2: float = 1.5
    a3: float = 2.0
    a4: float = 0.3
    a5: float = 2.0
    a6: float = 0.3
    b1: float = 2.3
    b2: float = 1.2
    b3: float = 2.3
    b4: float = 1.2
    b5: float = 3.1
    b6: float = 1.8
    sigma_a: float = 150.0
    sigma_b: float = 250.0
    reading: str = "airframe"
    attitude_time_unit_s: float = 0.1
    # Trim (slow integral action, control/trim.py) under the "airframe" reading: integral
    # times of the attitude loops (57)–(59) and of the position/altitude loops (67)–(69);
    # 0 = none. The "si_literal" reading has none (the paper's laws exactly).
    attitude_integral_time_s: float = 1.0
    position_integral_time_s: float = 2.0

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if name in ("reading", "attitude_time_unit_s", "attitude_integral_time_s",
                        "position_integral_time_s"):
                continue
            if v <= 0:
                raise ValueError(f"{name} must be > 0 (s² + a·s + b must be stable)")
        if self.reading not in READINGS:
            raise ValueError(f"reading must be one of {READINGS}, not {self.reading!r}")
        if not 0.001 <= self.attitude_time_unit_s <= 1.0:
            raise ValueError("attitude_time_unit_s must be in [0.001, 1] s")
        for name in ("attitude_integral_time_s", "position_integral_time_s"):
            if not 0.0 <= getattr(self, name) <= 1000.0:
                raise ValueError(f"{name} must be in [0, 1000] s (0: no trim)")

    def attitude_law(self) -> tuple[tuple[float, float, float, float, float, float], float]:
        """(a1..a6, σ_a) in SI (s⁻¹, s⁻², rad/s²) for (57)–(59) under this reading."""
        a = (self.a1, self.a2, self.a3, self.a4, self.a5, self.a6)
        if self.reading == "si_literal":
            return a, self.sigma_a
        k = 1.0 / self.attitude_time_unit_s
        # Yaw (a1, a2) as printed: see the module notes on READINGS.
        return (a[0], a[1], a[2] * k, a[3] * k * k, a[4] * k, a[5] * k * k), self.sigma_a

    def integral_times(self) -> tuple[float, float]:
        """(attitude, position) trim integral times in s under this reading (0: none)."""
        if self.reading == "si_literal":
            return 0.0, 0.0
        return self.attitude_integral_time_s, self.position_integral_time_s

    def position_saturation(self) -> float:
        """σ_b in m/s² for (67)–(69) (as printed, under either reading)."""
        return self.sigma_b


@dataclass(frozen=True)
class Mcu1Params:
    """MCU1: its clock, its 50 Hz loop's phase after the IMU sample, its attitude filter."""

    loop_rate_hz: float = 50.0
    loop_phase_us: int = 3000
    clock_offset_us: int = 0
    clock_drift_ppm: float = 0.0
    remix_on_lateral: bool = True  # re-mix M1..M4 when MCU2's u_x, u_y arrive (see Mcu1)
    # Ground alignment before the flight: the aircraft at rest at its start attitude for this
    # long (0: none, the filter starts from the first in-flight sample and learns the bias).
    alignment_s: float = 10.0
    estimator: AttitudeEstimatorParams = field(default_factory=AttitudeEstimatorParams)

    def __post_init__(self) -> None:
        if self.loop_rate_hz <= 0 or round(1e6 / self.loop_rate_hz) < 1:
            raise ValueError("loop_rate_hz must be > 0 and give a period of at least 1 µs")
        if self.loop_phase_us < 0:
            raise ValueError("loop_phase_us must be ≥ 0")
        if not 0.0 <= self.alignment_s <= 600.0:
            raise ValueError("alignment_s must be in [0, 600]")


@dataclass(frozen=True)
class Mcu2Params:
    """MCU2: its clock and its latency-aware position Kalman filter."""

    clock_offset_us: int = 0
    clock_drift_ppm: float = 0.0
    accel_noise_m_s2: float = 0.3
    measurement_noise_m: float = 0.005
    # σ of the position filter's acceleration-bias random walk, per √s (position_estimator).
    accel_bias_walk_m_s2: float = 0.02
    # The vision-only acceleration observer's white-jerk σ (m/s³), for MCU1's accelerometer.
    jerk_noise_m_s3: float = 2.0
    # How long before its arrival an attitude frame's estimate was taken: MCU1's loop runs
    # 3 ms after the IMU sample and the 8-byte CAN frame takes ~0.2 ms (target_fix.py).
    attitude_age_us: int = 3200
    # The rotors' lag as a dead time in the filter's command history (command_history.py).
    command_lag_us: int = 40_000
    # Bring each fix forward from its exposure to now with the commands given since (the
    # latency-aware filter); false flies on the filter's state at the exposure — a plain
    # delayed loop, as a margin comparison (docs/margins.md).
    predict_to_now: bool = True
    # How far back MCU2 keeps MCU1's attitude frames: a sighting older than this has no
    # attitude and is not used (target_fix.py).
    attitude_history_s: float = 1.0
    rotate_by_yaw: bool = True
    # Cancel the main thrust's horizontal part with MCU1's attitude (see Mcu2.body_forces).
    compensate_tilt: bool = True

    def __post_init__(self) -> None:
        for name in ("accel_noise_m_s2", "measurement_noise_m", "jerk_noise_m_s3",
                     "accel_bias_walk_m_s2"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if not 0 <= self.attitude_age_us <= 100_000:
            raise ValueError("attitude_age_us must be in [0, 100000]")
        if not 0 <= self.command_lag_us <= 500_000:
            raise ValueError("command_lag_us must be in [0, 500000]")
        if not 0.1 <= self.attitude_history_s <= 60.0:
            raise ValueError("attitude_history_s must be in [0.1, 60]")


@dataclass(frozen=True)
class IdealSensorParams:
    """IDEAL POSITION SENSOR (not vision): truth + Gaussian noise every period, fixed latency."""

    period_us: int = 55_000
    phase_us: int = 0
    noise_m: float = 0.003
    latency_us: int = 40_000

    def __post_init__(self) -> None:
        if self.period_us <= 0:
            raise ValueError("period_us must be > 0")
        for name in ("noise_m", "latency_us"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")


VIDEO_MODES = ("auto", "on")


@dataclass(frozen=True)
class CameraParams(RenderOptions):
    """The `[camera]` section: the rig's exposure schedule and image degradations.

    Every camera of the rig (the `[[cameras]]` tables, `firmware_sim.vehicle.camera_rig`)
    exposes together at `period_us`/`phase_us` — one FRAME per exposure on the video link —
    and its frames are degraded alike (the `RenderOptions` fields, declared there once:
    pixel_noise_px, the σ of each target vertex's displacement before drawing, the sweepable
    "pixel noise"; image_noise, σ of additive per-pixel noise in grey levels; blur_sigma_px;
    brightness_gain/offset; image_noise_exact). `video`: "auto" runs the cameras when vision
    needs them (`session.position_source = "stereo"`); "on" also with another position
    source — the frames travel the video link to the ground station (which records them),
    while the fixes come from elsewhere.
    """

    # The paper's webcams are not noise-free: 2 grey levels of sensor noise by default (the
    # renderer's own default is the ideal image).
    image_noise: float = 2.0
    period_us: int = 55_000
    phase_us: int = 0
    bytes_per_pixel: int = 2  # YUY2 over USB, as the paper's webcams stream
    video: str = "auto"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.period_us <= 0:
            raise ValueError("period_us must be > 0")
        if self.phase_us < 0:
            raise ValueError("phase_us must be ≥ 0")
        if self.bytes_per_pixel <= 0:
            raise ValueError("bytes_per_pixel must be > 0")
        if self.video not in VIDEO_MODES:
            raise ValueError(f"video must be one of {VIDEO_MODES}, not {self.video!r}")

    def render_options(self) -> RenderOptions:
        """The degradations alone, as the renderer (and the camera process) takes them."""
        return RenderOptions(**{f.name: getattr(self, f.name)
                                for f in dataclasses.fields(RenderOptions)})


@dataclass(frozen=True)
class FailsafeParams:
    """The vehicle's failsafes (see docs/failsafes.md); times in s, limits in °/s and g.

    vision_stale_s: no fresh position fix for this long → MCU2 zero lateral thrust, MCU1 holds
    attitude and (on the accelerometer) altitude; vision_descend_s: still none after this long
    (from the last fix) → controlled descent and disarm on the ground; imu_stale_s: no valid
    IMU frame for this long (counted in MCU1 loop releases, T × loop rate) → MCU1 descends on
    MCU2's altitude and disarms on the ground; gyro_limit_dps / accel_limit_g: a frame beyond
    these (or non-finite) is implausible and not used; descent_rate_m_s: of every landing;
    link_lost_s: nothing received on the modem for this long → "modem lost" (a HEARTBEAT
    comes every ~1 s, so keep this above that); watchdog_period_us: MCU2's failsafe check.
    """

    enabled: bool = True
    vision_stale_s: float = 0.5
    vision_descend_s: float = 5.0
    imu_stale_s: float = 0.1
    gyro_limit_dps: float = 2000.0
    accel_limit_g: float = 16.0
    link_lost_s: float = 1.5
    descent_rate_m_s: float = 0.3
    watchdog_period_us: int = 20_000

    def __post_init__(self) -> None:
        for name in ("vision_stale_s", "imu_stale_s", "gyro_limit_dps", "accel_limit_g",
                     "link_lost_s", "descent_rate_m_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if not self.vision_descend_s > self.vision_stale_s:
            raise ValueError("vision_descend_s must be > vision_stale_s")
        if self.watchdog_period_us <= 0:
            raise ValueError("watchdog_period_us must be > 0")


@dataclass(frozen=True)
class DownlinkParams:
    """The `[downlink]` section: the vehicle radio's transmit queue
    (firmware_sim/downlink_scheduler.py, firmware_sim/telemetry_plan.py).

    telemetry_share     the most of the modem's capacity the periodic telemetry streams may
                        plan for (worst-case frame sizes); streams are thinned to fit it
    reply_queue_frames  answers to the GCS (COMMAND_ACK, PARAM_VALUE, …) that may wait for
                        the wire; one more is dropped (counted; the GCS asks again)
    """

    telemetry_share: float = 0.5
    reply_queue_frames: int = 64

    def __post_init__(self) -> None:
        if not 0.0 < self.telemetry_share <= 1.0:
            raise ValueError("telemetry_share must be in (0, 1]")
        if self.reply_queue_frames < 1:
            raise ValueError("reply_queue_frames must be ≥ 1")
