"""The vehicle side's configuration sections: control gains, the two MCUs, the ideal sensor.

The whole session tree (with the ground station's and the session's own sections) is put
together in `tools/config.py`; each side only defines what it owns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from firmware_sim.mcu1.attitude_estimator import AttitudeEstimatorParams


@dataclass(frozen=True)
class ControlGains:
    """Table I gains and Table II saturations (units: s⁻¹, s⁻² and rad/s², m/s²)."""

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

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if v <= 0:
                raise ValueError(f"{name} must be > 0 (s² + a·s + b must be stable)")


@dataclass(frozen=True)
class Mcu1Params:
    """MCU1: its clock, its 50 Hz loop's phase after the IMU sample, its attitude filter."""

    loop_rate_hz: float = 50.0
    loop_phase_us: int = 3000
    clock_offset_us: int = 0
    clock_drift_ppm: float = 0.0
    remix_on_lateral: bool = True  # re-mix M1..M4 when MCU2's u_x, u_y arrive (see Mcu1)
    estimator: AttitudeEstimatorParams = field(default_factory=AttitudeEstimatorParams)

    def __post_init__(self) -> None:
        if self.loop_rate_hz <= 0 or round(1e6 / self.loop_rate_hz) < 1:
            raise ValueError("loop_rate_hz must be > 0 and give a period of at least 1 µs")
        if self.loop_phase_us < 0:
            raise ValueError("loop_phase_us must be ≥ 0")


@dataclass(frozen=True)
class Mcu2Params:
    """MCU2: its clock and its latency-aware position Kalman filter."""

    clock_offset_us: int = 0
    clock_drift_ppm: float = 0.0
    accel_noise_m_s2: float = 0.3
    measurement_noise_m: float = 0.005
    rotate_by_yaw: bool = True
    # Cancel the main thrust's horizontal part with MCU1's attitude (see Mcu2.body_forces).
    compensate_tilt: bool = True

    def __post_init__(self) -> None:
        for name in ("accel_noise_m_s2", "measurement_noise_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")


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




@dataclass(frozen=True)
class CameraParams:
    """The stereo rig's exposure schedule and image degradations (rig geometry: paper default).

    pixel_noise_px: σ of an i.i.d. Gaussian displacement of every target vertex before
    drawing (the sweepable "pixel noise"); image_noise: σ of additive per-pixel noise in grey
    levels; blur_sigma_px: Gaussian blur; brightness_gain/offset: exposure change.
    """

    period_us: int = 55_000
    phase_us: int = 0
    pixel_noise_px: float = 0.0
    image_noise: float = 2.0
    blur_sigma_px: float = 0.0
    brightness_gain: float = 1.0
    brightness_offset: float = 0.0
    bytes_per_pixel: int = 2  # YUY2 over USB, as the paper's webcams stream

    def __post_init__(self) -> None:
        if self.period_us <= 0:
            raise ValueError("period_us must be > 0")
        for name in ("pixel_noise_px", "image_noise", "blur_sigma_px"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")
        if self.bytes_per_pixel <= 0:
            raise ValueError("bytes_per_pixel must be > 0")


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
