"""The camera part of seed 001: one downward camera over the coplanar landmarks, a frame every
vision period (33 ms; 10 ms in case 4).

The image source is the named option **projected points + Gaussian pixel noise**
(`firmware_sim.vehicle.landmarks.noisy_landmark_points`): the landmarks' exact projections
through the pinhole, plus i.i.d. N(0, σ²) px. It is the default, and the only source built, for
a reason of the paper's: it gives no image size, and its transients from B put the landmarks up
to ≈ 84° off the optical axis, which no image of f = 133 px holds — a rendered image would have
to clip them (`clip_to_image = true` applies the 320 × 240 sensor's bounds to the projections).

Each exposure hands the pixels (or None when not every landmark was seen) to `deliver`, which
the vehicle wires to the on-board program's frame task, and to the observers (the probe).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim.parts.wrench_plant import WrenchQuadrotor
from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.landmarks import (
    landmarks_array,
    noisy_landmark_points,
    project_landmarks,
)
from protocol.scheduler import PRIO_SENSOR, TaskSpec

Array = np.ndarray
#: After the IMU (its ʳy goes with the frame), before the law at the same instant: the paper's
#: simulation uses each image in the control period it is taken.
PRIO_LANDMARK_CAMERA = PRIO_SENSOR + 5


class LandmarkCamera:
    """Exposes every `period_us`; `deliver(t_us, uv | None)` gets each frame."""

    def __init__(self, plant: WrenchQuadrotor, camera: PinholeCamera, landmarks_w: Array,
                 period_us: int, noise_px: float = 0.0, clip_to_image: bool = True,
                 rng: np.random.Generator | None = None) -> None:
        if period_us <= 0:
            raise ValueError("period_us must be > 0")
        if noise_px > 0 and rng is None:
            raise ValueError("pixel noise needs a seeded rng")
        self.plant = plant
        self.camera = camera
        self.landmarks_w = landmarks_array(landmarks_w)
        self.period_us = int(period_us)
        self.noise_px = float(noise_px)
        self.clip_to_image = clip_to_image
        self.rng = rng
        self.deliver: Callable[[int, Array | None], None] | None = None
        self.observers: list[Callable[[int, Array], None]] = []
        self.frames = 0
        self.frames_incomplete = 0

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("camera", self.expose, self.period_us,
                         priority=PRIO_LANDMARK_CAMERA, computer="camera")]

    def view(self, R_WB: Array, p_WB: Array):
        """The frame at a body pose (paper frame): a LandmarkView in pixels."""
        if self.noise_px > 0:
            return noisy_landmark_points(self.camera, self.landmarks_w, R_WB, p_WB,
                                         self.noise_px, self.rng)  # type: ignore[arg-type]
        return project_landmarks(self.camera, self.landmarks_w, R_WB, p_WB)

    def seen(self, view) -> bool:
        """Every landmark found: inside the sensor (or, unclipped, in front of the camera)."""
        return view.all_visible if self.clip_to_image else bool(np.all(np.isfinite(view.uv)))

    def expose(self, t_us: int) -> None:
        v = self.view(self.plant.R_WB(), self.plant.p_WB())
        self.frames += 1
        uv = v.uv.copy() if self.seen(v) else None
        if uv is None:
            self.frames_incomplete += 1
        else:
            for obs in self.observers:
                obs(t_us, uv)
        if self.deliver is not None:
            self.deliver(t_us, uv)
