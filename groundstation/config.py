"""The ground station's configuration section (`[vision]`)."""

from __future__ import annotations

from dataclasses import dataclass

# What the station sends for each located pair (docs/architecture.md, "The position fix"):
# "centroid" — the paper's measurement: the target's gravity centre relative to the aircraft
#   (body frame, LANDING_TARGET); MCU2 turns it into a position with MCU1's attitude at the
#   exposure;
# "6dof" — the aircraft's position from a 6-DoF fit of the target to the vertices, in the
#   scenario frame (VISION_POSITION_ESTIMATE): ≈ 0.2–0.3 m of error per px of vertex noise;
# "attitude_prior" — the 6-DoF fit with the ATTITUDE telemetry as a 2° prior.
POSE_METHODS = ("centroid", "6dof", "attitude_prior")


@dataclass(frozen=True)
class VisionParams:
    """The ground PC's vision job.

    processing_ms is the *modelled* time from a pair's arrival to its fix leaving for the modem
    on `SimClock` sessions (the host's own processing time is measured and reported, but never
    lets the host's speed change the flight).
    """

    processing_ms: float = 10.0
    # The epipolar inlier test (stereo_pipeline, "Inlier rule"): the assumed noise σ of each
    # detected vertex coordinate sets the Sampson threshold τ = 3.29 σ (99.9 % of correct pairs
    # kept); an explicit inlier_threshold_px replaces that rule.
    vertex_noise_px: float = 0.6
    inlier_threshold_px: float | None = None
    pose: str = "centroid"
    # With pose = "attitude_prior": the σ of the ATTITUDE telemetry as a prior (0: taken as
    # exact, only the translation fitted). use_attitude_prior = true is the older spelling of
    # pose = "attitude_prior".
    use_attitude_prior: bool = False
    attitude_prior_std_deg: float = 2.0

    def __post_init__(self) -> None:
        if self.processing_ms < 0:
            raise ValueError("processing_ms must be ≥ 0")
        if not self.vertex_noise_px > 0:
            raise ValueError("vertex_noise_px must be > 0")
        if self.inlier_threshold_px is not None and not self.inlier_threshold_px > 0:
            raise ValueError("inlier_threshold_px must be > 0")
        if not 0.0 <= self.attitude_prior_std_deg < 90.0:
            raise ValueError("attitude_prior_std_deg must be in [0, 90)")
        if self.pose not in POSE_METHODS:
            raise ValueError(f"pose must be one of {POSE_METHODS}, not {self.pose!r}")
        if self.use_attitude_prior:
            if self.pose == "6dof":
                raise ValueError("use_attitude_prior = true contradicts pose = \"6dof\"")
            object.__setattr__(self, "pose", "attitude_prior")
        elif self.pose == "attitude_prior":
            object.__setattr__(self, "use_attitude_prior", True)

    def inlier_threshold(self) -> float:
        """The Sampson threshold (px) in use: the explicit one, else 3.29 × vertex_noise_px."""
        from groundstation.vision.stereo_pipeline import inlier_threshold_for_noise

        if self.inlier_threshold_px is not None:
            return float(self.inlier_threshold_px)
        return inlier_threshold_for_noise(self.vertex_noise_px)


@dataclass(frozen=True)
class UplinkParams:
    """The `[uplink]` section: the ground station's modem sender (groundstation/uplink_scheduler).

    gcs_share        the share of the modem's capacity (baud / bits_per_byte bytes/s) that
                     forwarded GCS traffic may use — a token bucket of that many whole bytes/s
    gcs_burst_bytes  the bucket's depth: how much GCS traffic may go at once after a quiet
                     spell (≥ 280, one MAVLink 2 frame of the largest size, signed)
    gcs_queue_frames GCS frames that may wait for the wire; one more is dropped (counted)
    gcs_max_wait_ms  a GCS frame that could not start within this is dropped (counted): a
                     command that old has been retried or given up by the GCS
    station_queue_frames  the station's own HEARTBEAT/TIMESYNC frames that may wait
    """

    gcs_share: float = 0.25
    gcs_burst_bytes: int = 560
    gcs_queue_frames: int = 32
    gcs_max_wait_ms: float = 2000.0
    station_queue_frames: int = 8

    def __post_init__(self) -> None:
        if not 0.0 < self.gcs_share <= 1.0:
            raise ValueError("gcs_share must be in (0, 1]")
        if self.gcs_burst_bytes < 280:
            raise ValueError("gcs_burst_bytes must be ≥ 280 (one signed MAVLink 2 frame of "
                             "the largest size)")
        if not self.gcs_max_wait_ms > 0:
            raise ValueError("gcs_max_wait_ms must be > 0")
        if self.gcs_queue_frames < 1 or self.station_queue_frames < 1:
            raise ValueError("gcs_queue_frames and station_queue_frames must be ≥ 1")
