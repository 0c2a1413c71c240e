"""The aircraft's stereo rig: a camera rig of two cameras, with the pair's calibration.

Seed 000 (section IV): two Logitech Pro5000 webcams, 320×240, frames sent to the ground PC
over USB. The paper gives no mount geometry; the default (`camera_rig.PAPER_STEREO`, also
`StereoRig.paper_default()`) uses the project's scenario conventions: both cameras look along
body −y, a 12 cm baseline (see `camera_rig`).

Image formation: exact-area rendering of the scene to 8 bits (`scene.render_target_view`, with
the optional vertex "pixel noise"), then lens blur, exposure and sensor noise
(`image_model.finish`). Every random draw comes from the generator passed in, in a fixed order,
so a seed reproduces the frames bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.camera_rig import PAPER_STEREO, CameraRig, build_rig
from firmware_sim.vehicle.image_model import RenderOptions
from firmware_sim.vehicle.scene import TargetScene
from protocol.stereo_calibration import StereoCalibration

Array = np.ndarray

# Camera axes in body coordinates (columns): x_C = −x_B, y_C = −z_B, z_C = −y_B.
R_BODY_CAMERA_DEFAULT = PAPER_STEREO[0].R_BC()


@dataclass(frozen=True)
class StereoRender:
    """A rendered stereo pair with the renderer's truth, for benchmarks and tests.

    `*_true_px`: the 8 target vertices projected by OpenCV (contract order, distortion
    included); `*_drawn_px`: where they were drawn (true + pixel noise). NaN if behind a lens.
    """

    left: Array
    right: Array
    left_true_px: Array
    right_true_px: Array
    left_drawn_px: Array
    right_drawn_px: Array


class StereoRig(CameraRig):
    """Two cameras on the body (left = camera 0, right = camera 1), the scene they see and
    how frames are degraded."""

    def __init__(self, left: PinholeCamera, right: PinholeCamera,
                 options: RenderOptions | None = None, scene: TargetScene | None = None,
                 names: tuple[str, str] = ("left", "right")) -> None:
        if left.size != right.size:
            raise ValueError("the two cameras of a stereo rig must have the same image size")
        super().__init__((left, right), options, scene, names)

    @property
    def left(self) -> PinholeCamera:
        return self.cameras[0]

    @property
    def right(self) -> PinholeCamera:
        return self.cameras[1]

    @staticmethod
    def paper_default(options: RenderOptions | None = None,
                      scene: TargetScene | None = None) -> StereoRig:
        """The project's default rig: 320×240, f = 300 px, 12 cm baseline (`PAPER_STEREO`)."""
        rig = build_rig(PAPER_STEREO, options, scene)
        assert isinstance(rig, StereoRig)
        return rig

    def calibration_parameters(self) -> dict[str, Any]:
        """The rig's exact calibration as plain arrays (StereoCalibration's fields).

        OpenCV's stereo layout: X_R = R·X_L + T; and the left camera's mount on the body,
        X_B = R_BL·X_L + T_BL.
        """
        R_BL, t_L = self.left.R_BC, self.left.t_BC
        R_BR, t_R = self.right.R_BC, self.right.t_BC
        return {
            "K1": self.left.K, "D1": np.array(self.left.dist, dtype=float),
            "K2": self.right.K, "D2": np.array(self.right.dist, dtype=float),
            "R": R_BR.T @ R_BL, "T": R_BR.T @ (t_L - t_R), "image_size": self.left.size,
            "R_BL": np.array(R_BL, dtype=float), "T_BL": np.array(t_L, dtype=float),
        }

    def calibration(self) -> StereoCalibration:
        """The rig's exact calibration, as the ground station should receive it (a YAML file
        written by groundstation.vision.calibration.save_calibration)."""
        return StereoCalibration(**self.calibration_parameters())

    def render_pair(
        self, R_world_body: Array, p_world_body: Array, rng: np.random.Generator
    ) -> tuple[Array, Array]:
        """(left, right) BGR uint8 frames for the body pose given (eq. 24 rotation)."""
        left, right = self.render(R_world_body, p_world_body, rng)
        return left, right

    def render_pair_with_truth(
        self, R_world_body: Array, p_world_body: Array, rng: np.random.Generator
    ) -> StereoRender:
        """The frames and the vertices' true and drawn pixel positions."""
        r = self.render_with_truth(R_world_body, p_world_body, rng)
        return StereoRender(left=r.images[0], right=r.images[1], left_true_px=r.true_px[0],
                            right_true_px=r.true_px[1], left_drawn_px=r.drawn_px[0],
                            right_drawn_px=r.drawn_px[1])
