"""The ground PC's per-frame job: a stereo pair in, a measurement (or a clean "not found") out.

Detection of the target's 8 vertices in each image (`vision.detection`), then the paper's
stereo chain (`vision.stereo_pipeline`: inliers under the calibrated epipolar geometry,
Hartley–Sturm correction, linear triangulation). Its result is the target's gravity centre
relative to the aircraft (`TargetSighting`, body frame: the paper's measurement, which MCU2
turns into a position with the IMU's attitude) and, from the 6-DoF fit of the known target, a
position of the aircraft (`PositionMeasurement`, the `vision.pose = "6dof"` option). Both carry
the frame's *exposure* stamp, which MCU2's latency-aware filter needs. The ground station knows
the aircraft only through these frames: it never reads the simulator's truth.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from groundstation.vision.calibration import StereoCalibration
from groundstation.vision.detection import (
    DetectionResult,
    detect_target_vertices_many,
    search_box,
    track_target_vertices_many,
)
from groundstation.vision.stereo_pipeline import (
    DEFAULT_ATTITUDE_PRIOR_STD_DEG,
    MIN_INLIERS,
    MIN_INLIERS_CENTRE,
    StereoFix,
    locate_from_points,
    resolve_inlier_threshold,
)
from protocol.records import PositionMeasurement, TargetSighting
from protocol.target import TargetGeometry


@dataclass
class VisionResult:
    """Outcome of one stereo pair."""

    exposure_us: int
    measurement: PositionMeasurement | None  # the 6-DoF (or attitude-prior) fit (not made
    # for pose "centroid", which sends the centre: see VisionProcessor)
    fix: StereoFix | None
    reason: str  # "ok" or why the target was not found
    cpu_ms: float  # host time spent on detection + geometry
    detect_ms: float = float("nan")  # of which: detection in both images
    locate_ms: float = float("nan")  # of which: the stereo geometry (nan if not reached)
    sighting: TargetSighting | None = None  # the gravity centre, body frame (the default)


class VisionProcessor:
    """Per-pair pipeline with counters.

    Its only other state is where the target was last seen in each image: the detector looks
    there first (`detection.search_box`), which saves time and changes no result (the whole
    image is searched whenever the box does not hold the complete target).
    """

    def __init__(self, calib: StereoCalibration | None, target: TargetGeometry,
                 inlier_threshold_px: float | None = None, *,
                 vertex_noise_px: float | None = None,
                 attitude_prior_std_rad: float = math.radians(DEFAULT_ATTITUDE_PRIOR_STD_DEG),
                 pose: str = "centroid") -> None:
        """`inlier_threshold_px`: Sampson-distance threshold (px) of the epipolar inlier test,
        as given; or, by default, τ = 3.29 σ for the vertex noise σ = `vertex_noise_px`
        (default 0.6 px, τ = 1.97 px) — the chi-square rule of `stereo_pipeline`. Give σ for
        the cameras' real pixel noise, not both. `attitude_prior_std_rad`: the σ given to an
        attitude prior passed to `process` (0: taken as exact; see
        `stereo_pipeline.locate_from_points`). `calib` None: a station without a stereo rig
        (one camera looking down, say) — every frame is counted, none located."""
        self.calib = calib
        self.target = target
        # "centroid": a pair counts as located when it gives the target's gravity centre (a
        # sighting), and the 6-DoF fit, which nothing then reads, is skipped (the fix's
        # position fields are NaN, `measurement` None); "6dof" / "attitude_prior": located
        # when it gives the fitted position.
        self.pose = pose
        self.inlier_threshold_px = resolve_inlier_threshold(inlier_threshold_px, vertex_noise_px)
        self.attitude_prior_std_rad = float(attitude_prior_std_rad)
        self.frames = 0
        self.located = 0
        self.not_found: dict[str, int] = {}
        # Each camera's lens model for the detector (edges are fitted undistorted).
        self._lenses = [(calib.K1, calib.D1), (calib.K2, calib.D2)] if calib else []
        self._boxes: list[tuple[int, int, int, int] | None] = [None, None]
        # Tracking (detection.track_target_vertices_many): the previous pair's vertices seed
        # the next pair's refinement; a full detection runs on any miss and at least every
        # `redetect_every` pairs (1 s at 18 FPS), so a target swapped or recoloured in view
        # is noticed within a second.
        self.redetect_every = 18
        self.tracked = 0  # pairs found by tracking
        self.detected = 0  # pairs that ran the full detection
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._since_detect = 0
        # After a lost track, the next `track_backoff` pairs go straight to detection: with
        # vertex noise of pixels (or fast motion) tracking fails every time and would only
        # add its cost.
        self.track_backoff = 8
        self._skip_tracking = 0

    def _detect(self, left: np.ndarray, right: np.ndarray
                ) -> tuple[DetectionResult, DetectionResult | None]:
        """Both images' vertices: by tracking when the previous pair was found and a full
        detection is not due, else (or when tracking loses either image) by detection."""
        if self._skip_tracking > 0:
            self._skip_tracking -= 1
        elif self._previous is not None and self._since_detect < self.redetect_every:
            tl, tr = track_target_vertices_many([left, right], list(self._previous),
                                                self._lenses)
            if tl.found and tr.found:
                self.tracked += 1
                self._since_detect += 1
                self._previous = (tl.vertices_px, tr.vertices_px)
                return tl, tr
            self._skip_tracking = self.track_backoff
        self.detected += 1
        self._since_detect = 0
        dl, dr = detect_target_vertices_many([left, right], self._lenses,
                                             stop_at_first_miss=True, search_boxes=self._boxes)
        assert dl is not None
        for k, (d, img) in enumerate(((dl, left), (dr, right))):
            if d is not None:  # an image not examined keeps its box
                self._boxes[k] = (None if d.vertices_px is None else
                                  search_box(d.vertices_px, (img.shape[1], img.shape[0])))
        self._previous = ((dl.vertices_px, dr.vertices_px)
                          if dl.found and dr is not None and dr.found else None)
        return dl, dr

    def process_frame(self, exposure_us: int, images: tuple[np.ndarray, ...],
                      attitude_prior: np.ndarray | None = None) -> VisionResult:
        """One frame of the rig: a stereo pair goes through `process`; any other frame (or
        any frame without a stereo calibration) is counted, not located."""
        if self.calib is not None and len(images) == 2:
            return self.process(exposure_us, images[0], images[1], attitude_prior)
        self.frames += 1
        reason = f"not found: no stereo pair ({len(images)} image(s), " + \
            ("no stereo calibration)" if self.calib is None else "not two)")
        key = reason.split(":", 1)[-1].strip()
        self.not_found[key] = self.not_found.get(key, 0) + 1
        return VisionResult(exposure_us, None, None, reason, 0.0)

    def process(self, exposure_us: int, left: np.ndarray, right: np.ndarray,
                attitude_prior: np.ndarray | None = None) -> VisionResult:
        """Locate the aircraft in one stereo pair.

        `attitude_prior` (R world←body, from the vehicle's ATTITUDE telemetry) lets the fit
        estimate only the translation: from one 0.40 m target at 1.4 m, a full 6-DoF fit
        confuses a small camera tilt with a sideways slide (≈ 0.1 m lateral noise at 0.5 px),
        while with the IMU's attitude the lateral error is ≈ 2 mm — the paper's split too:
        vision for position, the IMU for attitude.
        """
        if self.calib is None:
            return self.process_frame(exposure_us, (left, right), attitude_prior)
        t0 = time.perf_counter()
        self.frames += 1
        dl, dr = self._detect(left, right)
        t1 = time.perf_counter()
        fix = None
        if dl.vertices_px is None:
            reason = f"left image: {dl.reason}"
        elif dr is None or dr.vertices_px is None:
            reason = f"right image: {dr.reason if dr else 'not processed'}"
        else:
            centroid = self.pose == "centroid"
            fix = locate_from_points(dl.vertices_px, dr.vertices_px, self.calib, self.target,
                                     self.inlier_threshold_px, attitude_prior=attitude_prior,
                                     attitude_prior_std_rad=self.attitude_prior_std_rad,
                                     min_inliers=MIN_INLIERS_CENTRE if centroid else MIN_INLIERS,
                                     six_dof=not centroid)
            reason = "ok" if fix is not None else "not found: too few epipolar inliers"
            if fix is not None and centroid and not np.isfinite(fix.target_body_m).all():
                fix, reason = None, "not found: no centre from the inliers"
        t2 = time.perf_counter()
        cpu_ms = (t2 - t0) * 1e3
        detect_ms = (t1 - t0) * 1e3
        locate_ms = (t2 - t1) * 1e3 if dr is not None and dr.vertices_px is not None else math.nan
        if fix is None:
            key = reason.split(":", 1)[-1].strip()
            self.not_found[key] = self.not_found.get(key, 0) + 1
            return VisionResult(exposure_us, None, None, reason, cpu_ms, detect_ms, locate_ms)
        self.located += 1
        p = fix.position_m
        meas = None
        if fix.inliers >= MIN_INLIERS and np.isfinite(p).all():
            meas = PositionMeasurement(exposure_us, (float(p[0]), float(p[1]), float(p[2])),
                                       float(fix.yaw_rad), "stereo")
        return VisionResult(exposure_us, meas, fix, "ok", cpu_ms, detect_ms, locate_ms,
                            self._sighting(exposure_us, fix))

    def _sighting(self, exposure_us: int, fix: StereoFix) -> TargetSighting | None:
        """The gravity centre of `fix` as a sighting (None when it has no centre)."""
        if not np.isfinite(fix.target_body_m).all():
            return None
        cx, cy, cz = (float(v) for v in fix.target_camera_m)
        d = math.sqrt(cx * cx + cy * cy + cz * cz)
        t = self.target
        return TargetSighting(
            exposure_us, tuple(float(v) for v in fix.target_body_m),  # type: ignore[arg-type]
            angle_x_rad=math.atan2(cx, cz), angle_y_rad=math.atan2(cy, cz), distance_m=d,
            size_x_rad=2.0 * math.atan2(0.5 * t.outer_width_m, d),
            size_y_rad=2.0 * math.atan2(0.5 * t.outer_height_m, d))
