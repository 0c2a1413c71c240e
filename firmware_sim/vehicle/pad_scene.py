"""Seed 003's landing pad as one downward camera sees it: an exact-area grey-level rendering.

The scene (protocol.landing_pad): level ground of one grey, a dark square pad on it, a white
"H" and a white marker square on the pad. The camera looks straight down along the body's
vertical axis (seed 003 §2: "the optical axis of the camera coincides with the vertical axis
of the UAV body frame").

Rendering model: the same as firmware_sim.vehicle.scene — every pixel gets the exact *area* of
its 1×1 footprint covered by each surface (a box filter, what an ideal sensor pixel
integrates) — but the H is not convex, and with corner noise none of its pieces need stay
convex, so scene.py's product-of-half-planes rasteriser (exact only along edges of convex
polygons) is not enough. Here the coverage comes from signed-area accumulation, the method of
font rasterisers (libart, font-rs): every polygon edge is cut where it crosses pixel rows and
columns; each piece, lying in one pixel, adds to that pixel the area between itself and the
pixel's right side and to the next pixel the rest of its height, and a running sum along each
row turns these into coverage. That is the winding-number integral over each pixel — exact
for any simple polygon, convex or not, corners included (tested against scene.py's
`coverage_at` on convex polygons and against a supersampled cv2.fillPoly on the H).
Work ∝ perimeter plus one running sum over the pad's bounding box.

Reused from scene.py without change: near-plane clipping of polygons in 3-D, clipping to the
canvas, and the lens-distortion canvas and remap (`ideal_canvas_geometry`,
`finish_distortion`). Pixel convention (OpenCV's): integer coordinates are pixel centres.

"Pixel noise" follows the project's convention (scene.py's `vertex_noise_px`): each projected
feature corner is displaced by the given amount before drawing, so the detector measures
the displaced corners from the image. Sensor noise is additive Gaussian noise in grey levels
from a seeded numpy Generator; the image is then rounded to uint8.

Default camera (`down_camera`): 640×480, 60° horizontal field of view (f = 554.3 px) — the
seed's evaluation FOV (§4: "FOV = 60°") with a VGA webcam's resolution, the same f as the
chapter-4 bench (benchmarks/bench_landing_estimators.py) — principal point at the image
centre (319.5, 239.5), no distortion, mounted as seed 002's downward camera: image x toward
the body's right, image y toward its back, optical axis along body z (down);
protocol.frames.body_to_down_camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from firmware_sim.rng import child_rng
from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.scene import (
    Z_NEAR_M,
    clip_polygon_near,
    clip_polygon_rect,
    finish_distortion,
    ideal_canvas_geometry,
)
from protocol.landing_pad import BORDER, H_CORNERS, MARKER, N_FEATURES, LandingPadGeometry

Array = np.ndarray

#: Camera axes in body FRD coordinates (columns): x_c = body right, y_c = body back, z_c = down.
R_BODY_DOWN_CAMERA = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))

DEFAULT_SENSOR_NOISE_GREY = 2.0  # σ of a webcam's read + shot noise at mid-grey, 0–255 levels


def down_camera(width: int = 640, height: int = 480, hfov_deg: float = 60.0) -> PinholeCamera:
    """A distortion-free pinhole looking down along body z, principal point at the centre."""
    if not 0.0 < hfov_deg < 180.0:
        raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return PinholeCamera(width=width, height=height, fx=f, fy=f, cx=(width - 1) / 2.0,
                         cy=(height - 1) / 2.0, R_BC=np.array(R_BODY_DOWN_CAMERA))


@dataclass(frozen=True)
class PadColours:
    """Grey levels (0–255) of the surfaces; white is 230, not 255, so noise is not clipped."""

    ground: float = 128.0
    pad: float = 30.0
    mark: float = 230.0  # the H and the marker


@dataclass(frozen=True)
class PadScene:
    """The pad (geometry and placement) and its colours."""

    pad: LandingPadGeometry = field(default_factory=LandingPadGeometry)
    colours: PadColours = field(default_factory=PadColours)


# --------------------------------------------------------------------------------------------
# Exact-area coverage of arbitrary polygons
# --------------------------------------------------------------------------------------------


def polygon_coverage(polygons: list[Array], width: int, height: int) -> Array:
    """Area of each pixel (height × width, float64) covered by the union of disjoint polygons.

    Polygons (M, 2) are in pixel coordinates (pixel (i, j) covers [i − ½, i + ½] ×
    [j − ½, j + ½]), either winding, simple (convex or not), anywhere (clipped to the grid).
    Disjoint polygons add; a pixel covered twice would read 2.
    """
    out = np.zeros((height, width))
    box = coverage_box(polygons, width, height)
    if box is not None:
        j0, i0, block = box
        out[j0:j0 + block.shape[0], i0:i0 + block.shape[1]] = block
    return out


def coverage_box(polygons: list[Array], width: int,
                 height: int) -> tuple[int, int, Array] | None:
    """`polygon_coverage` restricted to the polygons' bounding box: (row0, col0, block).

    None when nothing is drawn. Outside the box the coverage is 0.
    """
    pieces = [_edge_pieces(p, width, height) for p in polygons]
    pieces = [p for p in pieces if p is not None]
    if not pieces:
        return None
    j = np.concatenate([p[0] for p in pieces])
    i = np.concatenate([p[1] for p in pieces])
    if j.size == 0:
        return None
    w_here = np.concatenate([p[2] for p in pieces])
    w_next = np.concatenate([p[3] for p in pieces])
    j0, j1 = int(j.min()), int(j.max()) + 1
    i0, i1 = int(i.min()), min(int(i.max()) + 1, width)
    if i1 <= i0:
        return None
    stride = i1 - i0 + 2
    idx = (j - j0) * stride + (i - i0)
    n = (j1 - j0) * stride
    acc = np.bincount(idx, weights=w_here, minlength=n)
    acc += np.bincount(idx + 1, weights=w_next, minlength=n + 1)[:n]
    block = np.cumsum(acc.reshape(j1 - j0, stride)[:, : i1 - i0], axis=1)
    return j0, i0, block


def _edge_pieces(poly: Array, width: int, height: int) -> tuple[Array, ...] | None:
    """(row, column, weight here, weight in the next column) of every edge piece of a polygon.

    Coordinates are shifted by ½ so pixel (i, j) covers [i, i + 1) × [j, j + 1); the polygon
    is clipped to [0, W] × [0, H] (clipping a non-convex polygon to a rectangle adds edges
    along the rectangle that cancel in the sum, so the area stays exact). Each edge is cut at
    every integer x and y it crosses; a piece inside pixel (i, j) with height dy and mean x
    x̄ contributes dy·(i + 1 − x̄) to (i, j) and dy·(x̄ − i) to (i + 1, j), so that after the
    running sum along the row every pixel right of it holds dy. Signs make the inside +1.
    """
    P = np.asarray(poly, dtype=np.float64).reshape(-1, 2) + 0.5
    if P.shape[0] < 3 or not np.all(np.isfinite(P)):
        return None
    P = clip_polygon_rect(P, 0.0, 0.0, float(width), float(height))
    if P.shape[0] < 3:
        return None
    A = P
    B = np.roll(P, -1, axis=0)
    area2 = float(np.sum(A[:, 0] * B[:, 1] - B[:, 0] * A[:, 1]))
    if abs(area2) < 1e-12:
        return None
    sign = -1.0 if area2 > 0 else 1.0  # y down: area2 > 0 is clockwise on screen
    D = B - A
    n_e = A.shape[0]
    ts = [np.zeros(n_e), np.ones(n_e)]
    ids = [np.arange(n_e), np.arange(n_e)]
    for axis in (0, 1):
        lo = np.minimum(A[:, axis], B[:, axis])
        hi = np.maximum(A[:, axis], B[:, axis])
        first = np.floor(lo) + 1.0
        count = np.maximum(np.ceil(hi) - first, 0.0).astype(np.intp)
        total = int(count.sum())
        if total == 0:
            continue
        eid = np.repeat(np.arange(n_e), count)
        k = np.arange(total) - np.repeat(np.cumsum(count) - count, count) + first[eid]
        ts.append((k - A[eid, axis]) / D[eid, axis])
        ids.append(eid)
    t = np.concatenate(ts)
    eid = np.concatenate(ids)
    order = np.lexsort((t, eid))
    t, eid = t[order], eid[order]
    same = eid[1:] == eid[:-1]
    e = eid[:-1][same]
    t0, t1 = t[:-1][same], t[1:][same]
    y0 = A[e, 1] + t0 * D[e, 1]
    y1 = A[e, 1] + t1 * D[e, 1]
    dy = y1 - y0
    keep = dy != 0.0
    e, t0, t1, dy = e[keep], t0[keep], t1[keep], dy[keep]
    tm = 0.5 * (t0 + t1)
    xm = A[e, 0] + tm * D[e, 0]
    ym = A[e, 1] + tm * D[e, 1]
    i = np.clip(np.floor(xm).astype(np.intp), 0, width)
    j = np.clip(np.floor(ym).astype(np.intp), 0, height - 1)
    frac = xm - i
    dy = sign * dy
    return j, i, dy * (1.0 - frac), dy * frac


# --------------------------------------------------------------------------------------------
# The pad view
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PadView:
    """One rendering: the image and the 20 features, true and as drawn (contract order).

    `corners_true_px`: pinhole (OpenCV, distortion included) projections of the features;
    `corners_drawn_px`: where the renderer put them (true + corner noise). NaN for a feature
    behind the camera.
    """

    image: Array  # uint8 H×W grey, or float32 with float_output
    corners_true_px: Array  # (20, 2)
    corners_drawn_px: Array  # (20, 2)


def render_pad_view(
    camera: PinholeCamera,
    scene: PadScene,
    R_world_body: Array,
    p_world_body: Array,
    corner_noise_px: Array | None = None,
    noise_grey: float = 0.0,
    rng: np.random.Generator | None = None,
    float_output: bool = False,
) -> PadView:
    """Draw the pad as `camera` sees it with the body at (R_world_body, p_world_body) (NED).

    `corner_noise_px` (20, 2) displaces the projected features before drawing (in the ideal,
    undistorted image); when a feature lies behind the near plane the polygons are drawn
    clipped and without noise. `noise_grey` > 0 adds Gaussian sensor noise drawn from `rng`
    (required then). Returns uint8, or float32 (0–255, before rounding and noise clipping is
    still applied) with `float_output`.
    """
    if noise_grey < 0 or not math.isfinite(noise_grey):
        raise ValueError(f"noise_grey must be ≥ 0, got {noise_grey}")
    if noise_grey > 0 and rng is None:
        raise ValueError("noise_grey > 0 needs a seeded rng (numpy Generator)")
    w, h, origin = ideal_canvas_geometry(camera)
    o = np.asarray(origin, dtype=float)
    Pw = scene.pad.features_world()
    Pc = camera.points_in_camera(Pw, R_world_body, p_world_body)
    drawn_ideal = np.full((N_FEATURES, 2), np.nan)
    if float(Pc[:, 2].min()) >= Z_NEAR_M:
        uv = camera.project_ideal(Pc)
        if corner_noise_px is not None:
            noise = np.asarray(corner_noise_px, dtype=float)
            if noise.shape != (N_FEATURES, 2):
                raise ValueError(f"corner_noise_px must have shape ({N_FEATURES}, 2), "
                                 f"got {noise.shape}")
            uv = uv + noise
        drawn_ideal = uv
        polys = [uv[BORDER], uv[H_CORNERS], uv[MARKER]]
    else:
        polys = []
        for sl in (BORDER, H_CORNERS, MARKER):
            clipped = clip_polygon_near(Pc[sl])
            polys.append(camera.project_ideal(clipped) if clipped.shape[0] >= 3
                         else np.zeros((0, 2)))
        front = Pc[:, 2] > 1e-9
        drawn_ideal[front] = camera.project_ideal(Pc[front])
    col = scene.colours
    ideal = np.full((h, w), col.ground, dtype=np.float32)
    for layer, step in (([polys[0]], col.pad - col.ground),
                        ([polys[1], polys[2]], col.mark - col.pad)):
        box = coverage_box([p - o for p in layer], w, h)
        if box is not None:
            j0, i0, block = box
            view = ideal[j0:j0 + block.shape[0], i0:i0 + block.shape[1]]
            view += (block * step).astype(np.float32)
    image = finish_distortion(camera, ideal, origin)
    if noise_grey > 0:
        assert rng is not None
        noise = rng.standard_normal(image.shape, dtype=np.float32)
        noise *= np.float32(noise_grey)
        image = image + noise
    np.maximum(image, 0.0, out=image)
    np.minimum(image, 255.0, out=image)
    if not float_output:
        image = np.rint(image, out=image).astype(np.uint8)
    true_px = camera.project(Pw, R_world_body, p_world_body)
    drawn_px = drawn_ideal
    if camera.has_distortion:
        drawn_px = np.full((N_FEATURES, 2), np.nan)
        ok = np.all(np.isfinite(drawn_ideal), axis=1)
        if np.any(ok):
            drawn_px[ok] = camera.ideal_to_distorted(drawn_ideal[ok])
    return PadView(image=image, corners_true_px=true_px, corners_drawn_px=drawn_px)


@dataclass
class PadCamera:
    """A downward camera over the pad with its own seeded noise streams (`child_rng`).

    `corner_noise_px`: σ (px) of the per-frame Gaussian displacement of every drawn feature
    corner (the seed's "pixel noise" on correspondences, §6.2); `noise_grey`: σ of the sensor
    noise. The same seed gives the same images, frame for frame.
    """

    camera: PinholeCamera = field(default_factory=down_camera)
    scene: PadScene = field(default_factory=PadScene)
    noise_grey: float = DEFAULT_SENSOR_NOISE_GREY
    corner_noise_px: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.corner_noise_px < 0 or not math.isfinite(self.corner_noise_px):
            raise ValueError(f"corner_noise_px must be ≥ 0, got {self.corner_noise_px}")
        self._sensor_rng = child_rng(self.seed, "pad_camera.sensor")
        self._corner_rng = child_rng(self.seed, "pad_camera.corners")

    def render(self, R_world_body: Array, p_world_body: Array) -> PadView:
        """The next frame from this pose (draws fresh corner and sensor noise)."""
        noise = None
        if self.corner_noise_px > 0:
            noise = self._corner_rng.normal(0.0, self.corner_noise_px, (N_FEATURES, 2))
        return render_pad_view(self.camera, self.scene, R_world_body, p_world_body,
                               corner_noise_px=noise, noise_grey=self.noise_grey,
                               rng=self._sensor_rng)
