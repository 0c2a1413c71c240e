"""Seed 003's vision fix of a landing, as it travels ground station → vehicle.

The §6.1 estimate (`groundstation.vision.landing_disambiguation`) expressed for the vehicle:
its body's pose in the pad frame P (x to the pad's front, y to its right, z down into the
ground — the landing's inertial frame, `protocol.landing_pad`) and, when two frames gave image
velocities, its velocity there. Stamped with the camera's exposure (the capture instant), so
the vehicle can place a fix that arrives late where it belongs in time.

On the wire (`protocol.mavlink_mapping`): LANDING_TARGET (body FRD: the pad's centre seen from
the vehicle and the pad's orientation) and VISION_SPEED_ESTIMATE (ṗ in P).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class PadFix:
    """The vehicle's pose in the pad frame at `exposure_us` (session µs).

    position_m: body origin in P (m); quaternion: (w, x, y, z) of R_PB, body → pad;
    distance_m: the height above the pad plane (d of Prop. 6.1). `pad_centre_body_m`: the
    pad's centre seen from the vehicle in body FRD, −R_PBᵀ p — what LANDING_TARGET's x, y, z
    carry, and the part of the fix the image determines well: its direction is the pad's
    image position, its length follows from d, while the split of the image motion between
    R and p is ill-conditioned for a small pad far away (docs/seed003_landing.md).
    """

    exposure_us: int
    position_m: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    distance_m: float
    pad_centre_body_m: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True)
class PadVelocity:
    """ṗ of the body origin in the pad frame (m/s) at `t_us` (the mid-time of the two frames
    whose image velocities gave it, seed §3.2)."""

    t_us: int
    velocity_m_s: tuple[float, float, float]
