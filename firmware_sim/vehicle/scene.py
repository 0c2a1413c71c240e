"""The scene the stereo rig looks at, and each camera's exact-area view of it.

The scene (seed 000, section VII): a white board carrying a red rectangle that holds a smaller
white rectangle, same centre and orientation (protocol.target.TargetGeometry), in front of a
mid-grey background.

Rendering: each camera's view is the three nested convex polygons — board, red, white —
projected by its pinhole and drawn with exact-area edges (`raster`: the uniform background
by a template copy, interiors by fill, only the edge pixels computed); a rig of same-sized
pinhole cameras is drawn in one pass (`render_target_views`). All projected polygons are
convex: they are convex planar polygons clipped in 3-D against the camera's near plane
(Sutherland–Hodgman) and then projected by a pinhole.

Lens distortion: the view is rendered as an ideal pinhole image on a canvas large enough to
cover the whole distorted field of view, then every real (distorted) pixel pulls its value from
there through the camera's undistortion map (cv2.remap) — straight edges curve exactly as
OpenCV's lens model (the one cv2.projectPoints uses) says.

Pixel convention: OpenCV's — integer coordinates are pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.raster import (  # noqa: F401 (the rasteriser's public names, here too)
    clip_polygon_halfspace,
    clip_polygon_rect,
    coverage_at,
    render_convex_layers,
    render_nested_stacks,
)
from protocol.target import TargetGeometry

Array = np.ndarray

Z_NEAR_M = 0.01  # near clipping plane (m): geometry closer than 1 cm to a lens is not drawn


@dataclass(frozen=True)
class SceneColours:
    """BGR colours (0–255) of the scene's surfaces.

    White is 240, not 255, so additive image noise is not clipped (clipping would bias the
    edge profiles the detector measures).
    """

    background: tuple[float, float, float] = (128.0, 128.0, 128.0)
    board: tuple[float, float, float] = (240.0, 240.0, 240.0)
    outer: tuple[float, float, float] = (30.0, 30.0, 200.0)
    inner: tuple[float, float, float] = (240.0, 240.0, 240.0)


@dataclass(frozen=True)
class TargetScene:
    """The target on its board, placed in the scenario frame, with its colours."""

    target: TargetGeometry = field(default_factory=TargetGeometry)
    colours: SceneColours = field(default_factory=SceneColours)

    def board_world(self) -> Array:
        """The board's 4 corners in the scenario frame (4, 3), TL, TR, BR, BL from the front."""
        t = self.target
        a, b = t.board_width_m / 2.0, t.board_height_m / 2.0
        corners_t = np.array([(-a, b, 0.0), (a, b, 0.0), (a, -b, 0.0), (-a, -b, 0.0)])
        return corners_t @ t.R_world_target().T + np.asarray(t.centre_m, dtype=float)

    def vertices_world(self) -> Array:
        """The 8 target vertices (8, 3) in the contract order of protocol.target."""
        return self.target.vertices_world()

    @cached_property
    def world_points(self) -> Array:
        """Board corners then the 8 target vertices, (12, 3), computed once (read-only)."""
        pts = np.vstack([self.board_world(), self.vertices_world()])
        pts.setflags(write=False)
        return pts


# --------------------------------------------------------------------------------------------
# Geometry helpers
# --------------------------------------------------------------------------------------------


def clip_polygon_near(points_cam: Array, z_near: float = Z_NEAR_M) -> Array:
    """Sutherland–Hodgman clip of a planar polygon (N, 3, camera frame) to z ≥ z_near.

    Returns the clipped polygon (M, 3), M = 0 when it lies wholly behind the plane. Needed
    because a pinhole projection of points behind the lens flips them through the image.
    """
    P = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    if P.shape[0] == 0:
        return P
    return clip_polygon_halfspace(P, 2, z_near, keep_below=False)


def ideal_canvas_geometry(camera: PinholeCamera) -> tuple[int, int, tuple[int, int]]:
    """(width, height, origin) of the ideal-image canvas a camera's rendering needs.

    Without distortion it is the image itself; with distortion it is the bounding box of the
    undistortion map (plus a margin for bilinear interpolation).
    """
    if not camera.has_distortion:
        return camera.width, camera.height, (0, 0)
    mx, my = camera.distortion_maps
    x0 = int(np.floor(float(mx.min()))) - 2
    y0 = int(np.floor(float(my.min()))) - 2
    x1 = int(np.ceil(float(mx.max()))) + 3
    y1 = int(np.ceil(float(my.max()))) + 3
    return x1 - x0, y1 - y0, (x0, y0)


def finish_distortion(camera: PinholeCamera, ideal: Array, origin: tuple[int, int]) -> Array:
    """The camera's real image (float32, H×W×C) from its ideal-image canvas at `origin`."""
    if not camera.has_distortion:
        return ideal
    mx, my = camera.distortion_maps
    ox, oy = origin
    return cv2.remap(ideal, mx - np.float32(ox), my - np.float32(oy), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def project_polygon(
    camera: PinholeCamera, points_world: Array, R_world_body: Array, p_world_body: Array
) -> Array:
    """Ideal pixel coordinates of a planar world polygon, clipped to the camera's near plane."""
    Pc = clip_polygon_near(camera.points_in_camera(points_world, R_world_body, p_world_body))
    if Pc.shape[0] < 3:
        return np.zeros((0, 2))
    return camera.project_ideal(Pc)


# --------------------------------------------------------------------------------------------
# The target scene
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RenderedView:
    """One camera's rendering before post-processing, with the vertices actually drawn.

    `vertices_true_px` are OpenCV projections (distortion included) of the 8 target vertices;
    `vertices_drawn_px` are where the renderer put them (true + pixel noise). NaN for a vertex
    behind the camera.
    """

    image: Array  # float32 BGR, H×W×3
    vertices_true_px: Array  # (8, 2)
    vertices_drawn_px: Array  # (8, 2)


def _scene_polygons(camera: PinholeCamera, scene: TargetScene, R_world_body: Array,
                    p_world_body: Array, noise: Array) -> tuple[list[Array], Array, Array]:
    """The board and the two target quads in the camera's ideal pixels (drawing order), the
    drawn (noisy) ideal vertices (8, 2; NaN behind the lens) and the 12 scene points in the
    camera frame. A quad with a vertex behind the near plane is clipped and not perturbed."""
    R_CW, t_CW = camera.world_to_camera(R_world_body, p_world_body)
    Pc = scene.world_points @ R_CW.T + t_CW  # board corners, then the 8 vertices
    if float(Pc[:, 2].min()) >= Z_NEAR_M:  # the usual case: everything in front
        uv = camera.project_ideal(Pc)
        drawn_ideal = uv[4:] + noise
        return [uv[:4], drawn_ideal[:4], drawn_ideal[4:]], drawn_ideal, Pc
    board_c = clip_polygon_near(Pc[:4])
    board_uv = camera.project_ideal(board_c) if board_c.shape[0] >= 3 else np.zeros((0, 2))
    drawn_ideal = np.full((8, 2), np.nan)
    quads = []
    for k in (0, 1):
        sl = slice(4 * k, 4 * k + 4)
        quad_c = Pc[4:][sl]
        front = quad_c[:, 2] >= Z_NEAR_M
        if front.all():
            q_uv = camera.project_ideal(quad_c) + noise[sl]
            drawn_ideal[sl] = q_uv
        else:
            clipped = clip_polygon_near(quad_c)
            q_uv = (camera.project_ideal(clipped) if clipped.shape[0] >= 3
                    else np.zeros((0, 2)))
            if np.any(front):
                drawn_ideal[sl][front] = camera.project_ideal(quad_c[front])
        quads.append(q_uv)
    return [board_uv, quads[0], quads[1]], drawn_ideal, Pc


def _vertex_truth(camera: PinholeCamera, scene: TargetScene, Pc: Array, drawn_ideal: Array,
                  R_world_body: Array, p_world_body: Array) -> tuple[Array, Array]:
    """(true, drawn) pixel positions (8, 2) of the target vertices, distortion included."""
    if camera.has_distortion:
        true_px = camera.project(scene.world_points[4:], R_world_body, p_world_body)
        drawn_px = np.full((8, 2), np.nan)
        ok = np.all(np.isfinite(drawn_ideal), axis=1)
        if np.any(ok):
            drawn_px[ok] = camera.ideal_to_distorted(drawn_ideal[ok])
        return true_px, drawn_px
    # The pinhole formula is what cv2.projectPoints computes without distortion.
    Vc = Pc[4:]
    true_px = np.full((8, 2), np.nan)
    front = Vc[:, 2] > 1e-9
    true_px[front] = camera.project_ideal(Vc[front])
    return true_px, drawn_ideal


def _noise_or_zero(vertex_noise_px: Array | None) -> Array:
    return np.zeros((8, 2)) if vertex_noise_px is None else np.asarray(vertex_noise_px, float)


def render_target_view(
    camera: PinholeCamera,
    scene: TargetScene,
    R_world_body: Array,
    p_world_body: Array,
    vertex_noise_px: Array | None = None,
    float_output: bool = False,
) -> RenderedView:
    """Draw the scene as seen by `camera` with the body at the given pose.

    `vertex_noise_px` (8, 2) displaces the projected target vertices before drawing (the
    sweepable "pixel noise"); it is applied in the ideal (undistorted) image, so with a
    distorted lens the displacement in the final image is the noise times the lens Jacobian
    (≈ 1 for mild distortion). A rectangle with a vertex behind the near plane is drawn clipped
    and without noise. The image is BGR uint8, or float32 (0–255) with `float_output` for
    further processing.
    """
    w, h, origin = ideal_canvas_geometry(camera)
    col = scene.colours
    polys, drawn_ideal, Pc = _scene_polygons(camera, scene, R_world_body, p_world_body,
                                             _noise_or_zero(vertex_noise_px))
    work_float = float_output or camera.has_distortion
    ideal = render_convex_layers(
        w, h, origin, col.background, polys, [col.board, col.outer, col.inner],
        dtype=np.float32 if work_float else np.uint8,
    )
    image = finish_distortion(camera, ideal, origin)
    if work_float and not float_output:
        image = np.rint(np.clip(image, 0.0, 255.0)).astype(np.uint8)
    true_px, drawn_px = _vertex_truth(camera, scene, Pc, drawn_ideal, R_world_body,
                                      p_world_body)
    return RenderedView(image=image, vertices_true_px=true_px, vertices_drawn_px=drawn_px)


def render_target_views(
    cameras: tuple[PinholeCamera, ...],
    scene: TargetScene,
    R_world_body: Array,
    p_world_body: Array,
    vertex_noise_px: list[Array | None],
) -> list[RenderedView]:
    """`render_target_view` (8-bit) of every camera of a rig, the same images in one pass.

    Cameras without lens distortion and of one image size (the paper's pair) are drawn
    together (`raster.render_nested_stacks`, identical images); any other rig camera by
    camera.
    """
    cam0 = cameras[0]
    if len(cameras) < 2 or any(c.has_distortion or c.size != cam0.size for c in cameras):
        return [render_target_view(c, scene, R_world_body, p_world_body, n)
                for c, n in zip(cameras, vertex_noise_px, strict=True)]
    col = scene.colours
    parts = [_scene_polygons(c, scene, R_world_body, p_world_body, _noise_or_zero(n))
             for c, n in zip(cameras, vertex_noise_px, strict=True)]
    images = render_nested_stacks(cam0.width, cam0.height, (0, 0), col.background,
                                  [p[0] for p in parts], [col.board, col.outer, col.inner])
    views = []
    for c, img, (_, drawn_ideal, Pc) in zip(cameras, images, parts, strict=True):
        true_px, drawn_px = _vertex_truth(c, scene, Pc, drawn_ideal, R_world_body,
                                          p_world_body)
        views.append(RenderedView(image=img, vertices_true_px=true_px,
                                  vertices_drawn_px=drawn_px))
    return views
