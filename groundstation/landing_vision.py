"""Seed 003's vision sensor on the ground PC: a downward frame in, a pad fix out (§6.1).

Per frame: the pad's 20 corners (`pad_detection.detect_pad`), matched to the reference image
taken at the desired pose (`correspond`); Gaussian noise of σ px added to the current
correspondences and σ_v px/s to the image velocities — the seed's noise model of §6.2, "noise
on the correspondences and on the image velocities", drawn here from a seeded stream rather
than into the image (docs/seed003_landing.md, "Landing pad", says why); the homography and
differential estimates with the landing disambiguation (`landing_estimate`); the camera's
motion turned into the body's pose in the pad frame (`protocol.frames`). The image velocities
are the displacements of the *detected* corners between consecutive frames (their mid-time
points, `image_velocities`), so they carry the detector's own error plus σ_v.

A frame without the pad (out of view, too close, too far) gives no fix; the velocity needs two
consecutive frames with the pad.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from groundstation.vision.differential_planar import (
    decompose_planar_differential,
    estimate_planar_differential,
)
from groundstation.vision.landing_disambiguation import (
    landing_estimate,
    pick_velocity_by_known_normal,
)
from groundstation.vision.pad_detection import (
    PadDetection,
    correspond,
    detect_pad,
    image_velocities,
    to_calibrated,
)
from groundstation.vision.planar_homography import PlanarDegeneracyError
from protocol.frames import R_to_quat, camera_motion_to_body_pose
from protocol.landing_fix import PadFix, PadVelocity
from protocol.landing_pad import LandingPadGeometry

Array = np.ndarray


@dataclass(frozen=True)
class PadVisionParams:
    """The ground station's knowledge of the camera, the pad and the reference, and the
    noise study's σ values (px on correspondences, px/s on image velocities)."""

    K: Array  # 3×3 camera matrix (px)
    R_BC: Array  # camera axes in body FRD (columns)
    d0_m: float  # height of the reference (desired) pose above the pad
    pad: LandingPadGeometry = field(default_factory=LandingPadGeometry)
    correspondence_noise_px: float = 0.0
    velocity_noise_px_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.d0_m) and self.d0_m > 0):
            raise ValueError(f"d0_m must be > 0, got {self.d0_m}")
        for name in ("correspondence_noise_px", "velocity_noise_px_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be ≥ 0, got {v}")


@dataclass
class PadVisionStats:
    frames: int = 0
    fixes: int = 0
    velocities: int = 0
    not_found: int = 0
    degenerate: int = 0
    last_reason: str = ""


class PadVision:
    """Reference image → (per frame) PadFix and, from two frames, PadVelocity."""

    def __init__(self, params: PadVisionParams, reference_image: Array) -> None:
        self.p = params
        ref = detect_pad(reference_image, params.pad)
        if not ref.found:
            raise ValueError(f"the reference image shows no pad ({ref.reason})")
        self.reference = ref
        self.rng = np.random.default_rng([int(params.seed), zlib.crc32(b"pad_vision.noise")])
        self.p0 = np.array([0.0, 0.0, -params.d0_m])
        self.n_F = np.array([0.0, 0.0, 1.0])  # in the reference camera's axes (optical axis)
        self.stats = PadVisionStats()
        self._prev: tuple[int, PadDetection] | None = None

    def process(self, exposure_us: int, image: Array) -> tuple[PadFix | None, PadVelocity | None]:
        """One frame (exposed at `exposure_us`): the fix and, when the previous frame also
        showed the pad, the velocity at the two frames' mid-time."""
        p = self.p
        self.stats.frames += 1
        det = detect_pad(image, p.pad)
        prev, self._prev = self._prev, None
        if not det.found:
            self.stats.not_found += 1
            self.stats.last_reason = det.reason
            return None, None
        self._prev = (exposure_us, det)
        corr = correspond(self.reference, det)
        if not corr.found:
            self.stats.not_found += 1
            self.stats.last_reason = corr.reason
            return None, None
        ids = corr.ids
        x_cur_px = corr.x_cur_px + self.rng.normal(0.0, 1.0, corr.x_cur_px.shape) \
            * p.correspondence_noise_px
        x_ref = to_calibrated(corr.x_ref_px, p.K)
        x_cur = to_calibrated(x_cur_px, p.K)
        x_mid = x_dot = None
        t_mid = None
        if prev is not None:
            t0, det0 = prev
            dt = (exposure_us - t0) * 1e-6
            both = np.all(np.isfinite(det0.corners_px[ids]), axis=1)
            if dt > 0 and int(both.sum()) >= 4:
                x_mid, x_dot = image_velocities(det0.corners_px[ids][both],
                                                det.corners_px[ids][both], dt, p.K)
                f = 0.5 * (p.K[0, 0] + p.K[1, 1])
                x_dot = x_dot + self.rng.normal(0.0, 1.0, x_dot.shape) \
                    * (p.velocity_noise_px_s / f)
                t_mid = (t0 + exposure_us) // 2
        try:
            est = landing_estimate(x_ref, x_cur, p.d0_m, self.n_F)
            p_dot = None
            if x_dot is not None:
                # §3.2 on the mid-time points; the solution picked with the discrete R and
                # scaled by the discrete d (§6.1), as `landing_estimate` does
                B = estimate_planar_differential(x_mid, x_dot)
                sol, _ = pick_velocity_by_known_normal(
                    decompose_planar_differential(B, x_mid), est.R, self.n_F)
                p_dot = est.R @ (est.d * sol.v_over_d)
        except (PlanarDegeneracyError, ValueError, np.linalg.LinAlgError) as exc:
            self.stats.degenerate += 1
            self.stats.last_reason = f"estimate failed: {exc}"
            return None, None
        R_PB, pos = camera_motion_to_body_pose(est.R, est.p, p.R_BC, self.p0)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(R_PB)) and est.d > 0):
            self.stats.degenerate += 1
            return None, None
        fix = PadFix(exposure_us=int(exposure_us), position_m=tuple(map(float, pos)),
                     quaternion=R_to_quat(R_PB), distance_m=float(est.d))
        self.stats.fixes += 1
        vel = None
        if p_dot is not None and np.all(np.isfinite(p_dot)):
            pdot = np.asarray(p.R_BC, float) @ p_dot  # reference camera → pad axes
            vel = PadVelocity(t_us=int(t_mid), velocity_m_s=tuple(map(float, pdot)))
            self.stats.velocities += 1
        return fix, vel
