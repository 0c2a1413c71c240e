"""The camera part of seed 001: one downward camera over the coplanar landmarks, a frame every
vision period (33 ms; 10 ms in case 4).

Two image sources. The default is the named option **projected points + Gaussian pixel
noise** (`firmware_sim.vehicle.landmarks.noisy_landmark_points`): the landmarks' exact
projections through the pinhole, plus i.i.d. N(0, σ²) px — default for a reason of the
paper's: it gives no image size, and its transients from B put the landmarks up to ≈ 84° off
the optical axis, which no image of f = 133 px holds (`clip_to_image = true` applies the
320 × 240 sensor's bounds to the projections). **"rendered"** draws the landmarks as discs into
the camera's 8-bit image and finds them by blob detection (`firmware_sim.vehicle.
landmark_render`): the real pipeline, for flights that keep the landmarks in view.

Each exposure hands the pixels (or None when not every landmark was seen) to `deliver`, which
the vehicle wires to the on-board program's frame task, and to the observers (the probe).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim.parts.wrench_plant import WrenchQuadrotor
from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.image_model import RenderOptions
from firmware_sim.vehicle.landmark_render import detect_landmarks, label_like, render_landmarks
from firmware_sim.vehicle.landmarks import (
    LandmarkView,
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
    """Exposes every `period_us`; `deliver(t_us, uv | None)` gets each frame. Without a
    plant it only renders the poses it is given (`view`: the desired image at the goal)."""

    def __init__(self, plant: WrenchQuadrotor | None, camera: PinholeCamera, landmarks_w: Array,
                 period_us: int, noise_px: float = 0.0, clip_to_image: bool = True,
                 rng: np.random.Generator | None = None, *, rendered: bool = False,
                 landmark_radius_m: float = 0.03, image_noise: float = 0.0) -> None:
        if period_us <= 0:
            raise ValueError("period_us must be > 0")
        if (noise_px > 0 or image_noise > 0) and rng is None:
            raise ValueError("pixel noise needs a seeded rng")
        if rendered and not clip_to_image:
            raise ValueError("a rendered image holds only what falls on the sensor")
        self.rendered = rendered
        self.landmark_radius_m = float(landmark_radius_m)
        self.render_options = RenderOptions(pixel_noise_px=noise_px, image_noise=image_noise)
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

    def view(self, R_WB: Array, p_WB: Array) -> LandmarkView:
        """The frame at a body pose (paper frame): a LandmarkView in pixels."""
        if self.rendered:
            return self.rendered_view(R_WB, p_WB)
        if self.noise_px > 0:
            return noisy_landmark_points(self.camera, self.landmarks_w, R_WB, p_WB,
                                         self.noise_px, self.rng)  # type: ignore[arg-type]
        return project_landmarks(self.camera, self.landmarks_w, R_WB, p_WB)

    def image(self, R_WB: Array, p_WB: Array) -> Array:
        """The rendered 8-bit image at a body pose."""
        return render_landmarks(self.camera, self.landmarks_w, R_WB, p_WB,
                                self.landmark_radius_m, self.render_options, self.rng)

    def rendered_view(self, R_WB: Array, p_WB: Array) -> LandmarkView:
        """Render, detect; the blobs labelled by the landmarks they are nearest to (for the
        figures only: the law's moments do not depend on the order)."""
        n = len(self.landmarks_w)
        found = detect_landmarks(self.image(R_WB, p_WB), n)
        if found is None:
            return LandmarkView(uv=np.full((n, 2), np.nan), visible=np.zeros(n, dtype=bool))
        ref = project_landmarks(self.camera, self.landmarks_w, R_WB, p_WB).uv
        if np.all(np.isfinite(ref)):
            found = label_like(found, ref)
        return LandmarkView(uv=found, visible=np.ones(n, dtype=bool))

    def seen(self, view: LandmarkView) -> bool:
        """Every landmark found: inside the sensor (or, unclipped, in front of the camera)."""
        return view.all_visible if self.clip_to_image else bool(np.all(np.isfinite(view.uv)))

    def expose(self, t_us: int) -> None:
        if self.plant is None:
            raise RuntimeError("a camera without a plant can only render given poses (view)")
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
