"""A rig of N cameras on the body, built from the configuration, rendering the scene.

Each camera is a `CameraSpec` (the `[[cameras]]` tables): its resolution, intrinsics, lens
and mount on the body — the optical centre `position_m` and two body-frame directions, the
optical axis (z_C) and the image's downward axis (y_C), from which x_C = y_C × z_C. All of a
rig's cameras expose together (one FRAME on the video link per exposure, as a stereo pair
must for triangulation), so the exposure schedule and the image degradations are the rig's
(`[camera]`: `firmware_sim.config.CameraParams`). `build_rig` is the one constructor: the
paper's stereo pair (`PAPER_STEREO`, the default) is a `StereoRig`; any other set of cameras,
such as one camera looking down, is a `CameraRig`.

Rendering draws, in order: 16 standard normals per camera for its vertex noise (always, so
runs that differ only in σ share their random numbers), then each camera's sensor noise (when
`image_noise` > 0) — for the stereo pair exactly the order of the former `StereoRig`, so a
seed reproduces the frames bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.image_model import RenderOptions, finish, noise_bank
from firmware_sim.vehicle.scene import TargetScene, render_target_views

Array = np.ndarray
Vec3 = tuple[float, float, float]
TARGET_VERTICES = 8  # protocol.target's contract: the 8 vertices every render perturbs
MAX_CAMERAS = 255  # camera ids are one byte on the video link


def _unit(v: Vec3, name: str) -> Array:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"{name} must be a non-zero direction, not {v!r}")
    return a / n


@dataclass(frozen=True)
class CameraSpec:
    """One camera of the rig (a `[[cameras]]` table): pixels, intrinsics, lens, mount.

    `position_m`: the optical centre in the body frame (paper axes: x to M1, y to M4, z up);
    `optical_axis`, `image_down`: the camera's z_C and y_C as body-frame directions
    (orthogonal; normalised here). Its id on the video link is its index in the rig.
    """

    name: str = "camera"
    width: int = 320
    height: int = 240
    fx: float = 300.0
    fy: float = 300.0
    cx: float = 160.0
    cy: float = 120.0
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    position_m: Vec3 = (0.0, 0.0, 0.0)
    optical_axis: Vec3 = (0.0, -1.0, 0.0)
    image_down: Vec3 = (0.0, 0.0, -1.0)

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("name must not be empty")
        if not (0 < self.width <= 4096 and 0 < self.height <= 4096):
            raise ValueError("width and height must be in 1..4096 px (the video link's limit)")
        for key in ("fx", "fy"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key} must be > 0")
        z, y = _unit(self.optical_axis, "optical_axis"), _unit(self.image_down, "image_down")
        if abs(float(z @ y)) > 1e-6:
            raise ValueError("image_down must be orthogonal to optical_axis")

    def R_BC(self) -> Array:
        """Camera axes in body coordinates (columns x_C, y_C, z_C)."""
        z, y = _unit(self.optical_axis, "optical_axis"), _unit(self.image_down, "image_down")
        return np.column_stack([np.cross(y, z), y, z]) + 0.0  # + 0.0: no negative zeros

    def camera(self) -> PinholeCamera:
        return PinholeCamera(width=self.width, height=self.height, fx=self.fx, fy=self.fy,
                             cx=self.cx, cy=self.cy, dist=np.array(self.dist, dtype=float),
                             R_BC=self.R_BC(), t_BC=np.array(self.position_m, dtype=float))


# The project's default rig (seed 000 gives no mount geometry): two 320×240 webcams, f = 300
# px, looking along body −y (at the board when the aircraft hovers at (0, 1.40, 0.60) m with
# ψ = θ = φ = 0), camera axes x_C = −x_B, y_C = −z_B, z_C = −y_B, left camera at body
# (0.06, −0.05, 0) m, right at (−0.06, −0.05, 0) m: a 12 cm baseline, so in OpenCV stereo
# terms R = I, T = (−0.12, 0, 0) m.
PAPER_STEREO = (CameraSpec("left", position_m=(0.06, -0.05, 0.0)),
                CameraSpec("right", position_m=(-0.06, -0.05, 0.0)))


@dataclass(frozen=True)
class RigRender:
    """One exposure of every camera, with the renderer's truth (benchmarks and tests).

    `true_px[i]`: the 8 target vertices projected by OpenCV in camera i (contract order,
    distortion included); `drawn_px[i]`: where they were drawn (true + pixel noise). NaN
    behind a lens.
    """

    images: tuple[Array, ...]
    true_px: tuple[Array, ...]
    drawn_px: tuple[Array, ...]


class CameraRig:
    """N cameras on the body, the scene they see and how their frames are degraded.

    Cameras compare by identity (their distortion maps are cached per instance).
    """

    def __init__(self, cameras: tuple[PinholeCamera, ...] | list[PinholeCamera],
                 options: RenderOptions | None = None, scene: TargetScene | None = None,
                 names: tuple[str, ...] | None = None) -> None:
        if not 0 < len(cameras) <= MAX_CAMERAS:
            raise ValueError(f"a rig has 1..{MAX_CAMERAS} cameras, not {len(cameras)}")
        self.cameras = tuple(cameras)
        self.options = options if options is not None else RenderOptions()
        self.scene = scene if scene is not None else TargetScene()
        self.names = tuple(names) if names is not None else \
            tuple(f"camera{i}" for i in range(len(self.cameras)))
        if len(self.names) != len(self.cameras) or len(set(self.names)) != len(self.names):
            raise ValueError("every camera of a rig needs a name of its own")
        if self.options.image_noise > 0.0 and not self.options.image_noise_exact:
            for cam in self.cameras:  # drawn now, not at the first (timed) exposure
                noise_bank(self.options.image_noise, cam.width * cam.height * 3)

    @property
    def camera_ids(self) -> tuple[int, ...]:
        """The cameras' ids on the video link: their index in the rig."""
        return tuple(range(len(self.cameras)))

    def frame_bytes(self, bytes_per_pixel: int) -> int:
        """Bytes one exposure of every camera puts on the USB video link."""
        return sum(c.width * c.height * bytes_per_pixel for c in self.cameras)

    def render(self, R_world_body: Array, p_world_body: Array, rng: np.random.Generator
               ) -> tuple[Array, ...]:
        """One BGR uint8 image per camera for the body pose given (eq. 24 rotation)."""
        return self.render_with_truth(R_world_body, p_world_body, rng).images

    def render_with_truth(self, R_world_body: Array, p_world_body: Array,
                          rng: np.random.Generator) -> RigRender:
        """The images and the vertices' true and drawn pixel positions (draw order: module
        docstring)."""
        opt = self.options
        noise = [rng.standard_normal((TARGET_VERTICES, 2)) * opt.pixel_noise_px
                 for _ in self.cameras]
        views = render_target_views(self.cameras, self.scene, R_world_body, p_world_body,
                                    noise)
        images = tuple(finish(v.image, opt, rng) if opt.needs_post else v.image
                       for v in views)
        return RigRender(images, tuple(v.vertices_true_px for v in views),
                         tuple(v.vertices_drawn_px for v in views))


def build_rig(specs: tuple[CameraSpec, ...], options: RenderOptions | None = None,
              scene: TargetScene | None = None) -> CameraRig:
    """The rig the configuration describes: a `StereoRig` for two cameras, else a
    `CameraRig`. The one constructor of every rig."""
    from firmware_sim.vehicle.stereo_rig import StereoRig

    cams = tuple(s.camera() for s in specs)
    names = tuple(s.name for s in specs)
    if len(cams) == 2:
        return StereoRig(cams[0], cams[1], options, scene, names)
    return CameraRig(cams, options, scene, names)
