"""Seed 001's landmarks as a camera sees them: bright discs on the dark ground, rendered with
exact-area edges, and found again by blob detection — the "rendered images" image source.

Each landmark is a disc of radius r on the ground plane (z = 0), drawn as the projection of a
`DISC_SIDES`-gon through the pinhole (`firmware_sim.vehicle.scene`'s exact-coverage renderer),
its centre optionally displaced by N(0, σ²) px first (the same pixel noise as the projected
source), then the image-level effects of `RenderOptions` (sensor noise, blur). The detector
thresholds the 8-bit image, labels the connected blobs (OpenCV) and returns each blob's
intensity-weighted centroid. A frame counts only when exactly one blob per landmark is found.

The centroid of a disc's perspective image is not the image of its centre: the offset grows
as (r/Z)² and with the angle off the optical axis (a few tenths of a pixel for r = 3 cm at
0.5 m, `test_landmark_render.py`). The desired view s* is taken from a rendered image at the
goal, so the law's error vanishes there all the same.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.image_model import RenderOptions, finish
from firmware_sim.vehicle.scene import project_polygon, render_convex_layers

Array = np.ndarray
DISC_SIDES = 24
LANDMARK_GREY = 230.0
GROUND_GREY = 20.0


def disc_polygon(centre_w: Array, radius_m: float, sides: int = DISC_SIDES) -> Array:
    """The disc's boundary on the ground (z = 0) as a regular polygon of equal area."""
    c = np.asarray(centre_w, dtype=float).reshape(3)
    k = np.arange(sides) * 2 * math.pi / sides
    # The radius of the regular polygon with the disc's area.
    r = radius_m * math.sqrt(2 * math.pi / (sides * math.sin(2 * math.pi / sides)))
    return np.column_stack([c[0] + r * np.cos(k), c[1] + r * np.sin(k), np.full(sides, c[2])])


def render_landmarks(camera: PinholeCamera, landmarks_w: Array, R_WB: Array, p_WB: Array,
                     radius_m: float, options: RenderOptions | None = None,
                     rng: np.random.Generator | None = None) -> Array:
    """The camera's 8-bit grey image (height × width) of the landmark discs."""
    opt = options or RenderOptions()
    polys = []
    for c in np.asarray(landmarks_w, dtype=float).reshape(-1, 3):
        P = project_polygon(camera, disc_polygon(c, radius_m), R_WB, p_WB)
        if len(P) >= 3 and opt.pixel_noise_px > 0:
            if rng is None:
                raise ValueError("pixel noise needs a seeded rng")
            P = P + rng.normal(0.0, opt.pixel_noise_px, 2)  # the whole disc moves
        polys.append(P)
    inc = (LANDMARK_GREY - GROUND_GREY,)
    img = render_convex_layers(camera.width, camera.height, (0, 0), (GROUND_GREY,), polys,
                               [(LANDMARK_GREY,)] * len(polys), [inc] * len(polys))
    img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8).reshape(camera.height, camera.width)
    if opt.needs_post:
        if rng is None:
            raise ValueError("sensor noise needs a seeded rng")
        img8 = finish(img8, opt, rng)
    return img8


def detect_landmarks(image: Array, n: int, min_area_px: int = 3) -> Array | None:
    """Intensity-weighted centroids (n, 2) of the bright blobs, or None unless exactly n."""
    img = np.asarray(image)
    thr = 0.5 * (LANDMARK_GREY + GROUND_GREY)
    mask = (img > thr).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    blobs = [i for i in range(1, count) if stats[i, cv2.CC_STAT_AREA] >= min_area_px]
    if len(blobs) != n:
        return None
    w = np.clip(img.astype(np.float64) - GROUND_GREY, 0.0, None)
    out = np.zeros((n, 2))
    for j, i in enumerate(blobs):
        x0, y0 = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
        bw, bh = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
        # the blob's box grown by 2 px takes in its anti-aliased rim (below the threshold)
        xa, ya = max(0, x0 - 2), max(0, y0 - 2)
        xb, yb = min(img.shape[1], x0 + bw + 2), min(img.shape[0], y0 + bh + 2)
        W = w[ya:yb, xa:xb]
        ys, xs = np.mgrid[ya:yb, xa:xb]
        s = W.sum()
        out[j] = (float((W * xs).sum() / s), float((W * ys).sum() / s))
    return out


def label_like(found: Array, reference: Array) -> Array:
    """`found` reordered to match `reference` row by row (least total distance). The law's
    moments do not depend on the order; the figures' image trajectories do."""
    d = np.linalg.norm(found[:, None, :] - reference[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(d)
    out = np.empty_like(found)
    out[cols] = found[rows]
    return out
