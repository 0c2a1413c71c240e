"""The ground station's configuration section (`[vision]`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VisionParams:
    """The ground PC's vision job.

    processing_ms is the *modelled* time from a pair's arrival to its fix leaving for the modem
    on `SimClock` sessions (the host's own processing time is measured and reported, but never
    lets the host's speed change the flight).
    """

    processing_ms: float = 10.0
    inlier_threshold_px: float = 2.0
    # Fit only the translation, with the attitude from the vehicle's ATTITUDE telemetry.
    use_attitude_prior: bool = False

    def __post_init__(self) -> None:
        if self.processing_ms < 0:
            raise ValueError("processing_ms must be ≥ 0")
        if self.inlier_threshold_px <= 0:
            raise ValueError("inlier_threshold_px must be > 0")
