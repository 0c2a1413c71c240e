"""Seed 003's landing pad in an image: its 20 corners to sub-pixel accuracy, in the pad's order.

The seed's vision sensor (§6.1) needs the pad's feature points in the current image matched to
the same points in a *reference image* taken at the desired pose (the discrete algorithm), and
their image velocities (the differential one). The pad (protocol.landing_pad) is a dark square
on lighter ground carrying a white H and a white marker square; its 20 corners come in a
contract order (border 0–3, H 4–15, marker 16–19), so matching a detection to the reference is
matching indices.

Pipeline (each step says why):

1. **One threshold, Otsu's**: the pad is the darkest surface, and the pad-versus-rest split
   has the largest between-class variance whether the pad fills a third of the image or 1 %
   of it; the dark mask is then the pad with two holes, the H and the marker.
2. **Contours with hierarchy** (RETR_CCOMP): an outer dark contour that is a convex
   quadrilateral, whose largest hole is a 12-gon and next one a quadrilateral, with area ratios
   near the model's. A pad touching the image border is "partly out of view".
3. **Order**: the H's 12 vertices are put clockwise on screen (a camera above the pad sees the
   pad's clockwise-from-above order clockwise); their convex/reflex pattern
   (C C R R C C C C R R C C) leaves two cyclic shifts — the H's half-turn symmetry — and the
   marker decides: the homography fitted to each shift predicts the marker, and the shift
   whose prediction lands on the detected marker is the pad's order. The border and marker
   corners are then assigned by the same homography. Coarse corners come from lines fitted
   to each side's run of contour points (a few tenths of a pixel).
4. **Sub-pixel corners** from the sides, as groundstation.vision.detection does for seed 000's
   target: an ideal sensor integrates the scene over each pixel's area, so the sum of the
   normalised grey levels in a column (row, for steep sides) across a straight edge *is* the
   edge's sub-pixel position at that column's centre, with no model of the blur and no bias
   from the pixel grid. A window is used only if no other side of the pattern crosses it (a
   segment–rectangle test against all 19 other sides), which keeps windows away from corners
   and from the 4-cm gaps; window size follows the pattern's smallest clearance in pixels.
   The plateau levels (ground, pad, white) are pooled over all windows. A total-least-squares
   line per side (samples beyond 4 robust σ dropped), adjacent lines intersected; a second
   pass re-centres the windows on the refined lines. The marker's 0.08-m sides are the
   shortest: when they give fewer than three clean windows (beyond ~4–5 m with the default
   camera) its four corners are NaN and the pad is found from the other 16.

Every corner is measured from its own two sides, so a corner displaced on its own (the
renderer's corner noise, a real pad's printing error) is measured where it is, not where a
rigid model would put it.

Image velocities (`image_velocities`): the displacement of each corner between consecutive
frames over the frame time, at the mid-time point (second-order accurate there), in
calibrated coordinates. `track_corners` (pyramidal Lucas–Kanade, cv2.calcOpticalFlowPyrLK) is
the optical-flow alternative the seed's feature tracker corresponds to.

Never raises on odd input (None, wrong shape or dtype, blank, noise, no pad, a partial pad):
returns a detection whose `reason` starts with "not found:".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from protocol.landing_pad import (
    BORDER,
    H_CONVEX_PATTERN,
    H_CORNERS,
    MARKER,
    N_FEATURES,
    LandingPadGeometry,
)

Array = np.ndarray

# [start, end) of the border, the H and the marker in the contract order
_POLYGONS = tuple((sl.start, sl.stop) for sl in (BORDER, H_CORNERS, MARKER))


@dataclass(frozen=True)
class PadDetectionParams:
    """Thresholds of the pad detector (defaults suit the renderer and webcams).

    min_pad_area_px: smallest pad (px²) considered; below ~25×25 px the marker is < 3 px.
    min_contrast: smallest grey-level range of the image (a blank image has none).
    area_tolerance: largest relative mismatch of a contour's area and its polygon's.
    hole_ratio_factor: the H's and marker's area, as fractions of the pad's, may differ from
        the model's by this factor (perspective changes area ratios a little).
    min_window_half, max_window_half: half-length (px) of the refinement windows across an edge.
    min_samples: fewest clean windows a side of the border or the H needs (a line needs two).
    min_marker_samples: the same for the marker's sides; with fewer its corners are left out
        (NaN) — at 5–6 m its sides are 7–9 px long.
    max_refine_shift_px: largest move of a corner from its coarse contour estimate.
    border_margin_px: a pad contour this close to the image edge is partly out of view.
    """

    min_pad_area_px: float = 600.0
    min_contrast: float = 40.0
    area_tolerance: float = 0.15
    hole_ratio_factor: float = 2.0
    min_window_half: int = 2
    max_window_half: int = 5
    min_samples: int = 2
    min_marker_samples: int = 3
    max_refine_shift_px: float = 5.0
    border_margin_px: int = 2


_DEFAULT_PARAMS = PadDetectionParams()


@dataclass(frozen=True)
class PadDetection:
    """The 20 corners (20, 2) float64 in contract order, or None with the reason.

    Found pads always have the border's and the H's 16 corners; the marker's 4 are NaN when
    it is too small to measure. `coarse_px`: the contour-level corners the refinement
    started from; `threshold`: Otsu's grey level; `samples_per_side`: clean windows used per
    side (20 sides, polygon order).
    """

    corners_px: Array | None
    reason: str
    coarse_px: Array | None = None
    threshold: float | None = None
    samples_per_side: tuple[int, ...] = ()

    @property
    def found(self) -> bool:
        """True when all 20 corners were found."""
        return self.corners_px is not None


def _not_found(why: str, threshold: float | None = None) -> PadDetection:
    return PadDetection(corners_px=None, reason=f"not found: {why}", threshold=threshold)


# --------------------------------------------------------------------------------------------
# Input and segmentation
# --------------------------------------------------------------------------------------------


def _as_grey(image: object) -> tuple[Array | None, str]:
    """A uint8 grey image from grey/BGR uint8 or float (0–255) input, or None with a reason."""
    if not isinstance(image, np.ndarray):
        return None, f"not an image (got {type(image).__name__})"
    img = image
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        if img.dtype != np.uint8:
            if not np.issubdtype(img.dtype, np.number):
                return None, f"image dtype {img.dtype} is not numeric"
            img = np.clip(np.nan_to_num(img.astype(np.float32)), 0, 255).astype(np.uint8)
        code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        img = cv2.cvtColor(np.ascontiguousarray(img), code)
    if img.ndim != 2:
        return None, f"image must be H×W grey or H×W×3 BGR, got shape {image.shape}"
    if min(img.shape) < 8:
        return None, f"image too small ({img.shape[1]}×{img.shape[0]})"
    if img.dtype != np.uint8:
        if not np.issubdtype(img.dtype, np.number):
            return None, f"image dtype {img.dtype} is not numeric"
        img = np.rint(np.clip(np.nan_to_num(img.astype(np.float64)), 0, 255)).astype(np.uint8)
    return np.ascontiguousarray(img), ""


def _signed_area2(P: Array) -> float:
    """Twice the signed area (y down: > 0 is clockwise on screen)."""
    x, y = P[:, 0], P[:, 1]
    return float(x @ np.roll(y, -1) - np.roll(x, -1) @ y)


def _clockwise(P: Array) -> Array:
    """The polygon's vertices in clockwise-on-screen order."""
    return P if _signed_area2(P) > 0 else P[::-1].copy()


def _polygon(contour: Array, n: int, convex_hull: bool,
             accept: Callable[[Array], bool] | None = None) -> Array | None:
    """n vertices (n, 2) float approximating a contour (Douglas–Peucker), else None.

    Tolerances from 0.5 px up to 8 % of the perimeter are tried in turn; the first
    approximation with n vertices that `accept` (if given) approves is returned.
    """
    c = cv2.convexHull(contour) if convex_hull else contour
    peri = cv2.arcLength(c, True)
    if peri <= 0:
        return None
    eps_list = [0.5 + 0.25 * k for k in range(15)] + [f * peri for f in (0.01, 0.02, 0.03,
                                                                             0.05, 0.08)]
    tried: set[bytes] = set()
    for eps in eps_list:
        approx = cv2.approxPolyDP(c, eps, True).reshape(-1, 2).astype(np.float64)
        if len(approx) < n:
            break
        if len(approx) > n + 3:
            continue
        V = _drop_to(approx, n)
        key = V.tobytes()
        if key in tried:
            continue
        tried.add(key)
        if accept is None or accept(V):
            return V
    return None


def _drop_to(V: Array, n: int) -> Array:
    """Remove the vertices spanning the smallest triangles with their neighbours until n remain.

    Douglas–Peucker on a small polygon's pixel contour can keep both ends of a cut corner
    (a one-pixel chamfer) at every tolerance that keeps the true corners; such a vertex spans
    a far smaller triangle with its neighbours than a true corner does.
    """
    V = V.copy()
    while len(V) > n:
        a = np.roll(V, 1, axis=0) - V
        b = np.roll(V, -1, axis=0) - V
        area = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        V = np.delete(V, int(np.argmin(area)), axis=0)
    return V


def _convex_pattern(P: Array) -> tuple[bool, ...]:
    """Convex (True) / reflex per vertex of a clockwise-on-screen polygon."""
    a = P - np.roll(P, 1, axis=0)
    b = np.roll(P, -1, axis=0) - P
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]  # > 0: turning clockwise on screen
    return tuple(bool(c > 0) for c in cross)


def _h_shifts(V: Array) -> list[int]:
    """Cyclic shifts s with V[(k + s) % 12] convex exactly where the H's corner k is."""
    pattern = _convex_pattern(V)
    return [s for s in range(12)
            if all(pattern[(k + s) % 12] == H_CONVEX_PATTERN[k] for k in range(12))]


def _homography(src: Array, dst: Array) -> Array | None:
    """Least-squares homography src → dst (≥ 4 points), normalised DLT; None if degenerate."""
    H, _ = cv2.findHomography(src.astype(np.float64), dst.astype(np.float64), 0)
    if H is None or not np.all(np.isfinite(H)):
        return None
    return H


def _apply(H: Array, P: Array) -> Array:
    q = np.column_stack([P, np.ones(len(P))]) @ H.T
    return q[:, :2] / q[:, 2:3]


def _best_cyclic(pred: Array, det: Array) -> tuple[Array, float]:
    """`det` cyclically shifted to match `pred` (same orientation), and its max distance."""
    n = len(det)
    best, best_err = det, math.inf
    for s in range(n):
        cand = np.roll(det, -s, axis=0)
        err = float(np.max(np.hypot(*(cand - pred).T)))
        if err < best_err:
            best, best_err = cand, err
    return best, best_err


def _side_lines_from_contour(contour: Array, V: Array, bright_inside: bool) -> Array:
    """Polygon V's vertices (contour points) re-estimated from lines fitted to the contour.

    approxPolyDP's vertices are contour points, which cut corners by a pixel or more, and the
    contour runs through the centres of the dark boundary pixels, half a pixel off the edge.
    A total-least-squares line through the middle 60 % of each side's run of contour points,
    moved half a pixel toward the bright surface (into a hole, out of the pad), intersected
    with its neighbours, gives corners to a few tenths of a pixel — enough for the windows of
    the sub-pixel pass to avoid the pattern's 4-cm gaps. A side too short for a line keeps
    the approxPolyDP vertices.
    """
    pts = contour.reshape(-1, 2).astype(np.float64)
    n_pts = len(pts)
    n = len(V)
    lo_box, hi_box = pts.min(axis=0) - 3.0, pts.max(axis=0) + 3.0
    clockwise = _signed_area2(V) > 0
    out = V.astype(np.float64).copy()
    # A misplaced approxPolyDP vertex spoils its two runs; re-finding the runs from the
    # corners of the previous round and refitting converges in two or three rounds.
    for _ in range(3):
        idx = np.abs(pts[None, :, :] - out[:, None, :]).sum(axis=2).argmin(axis=1).tolist()
        if len(set(idx)) < n:
            break
        lines: list[tuple[Array, Array] | None] = []
        for k in range(n):
            a, b = idx[k], idx[(k + 1) % n]
            run = (b - a) % n_pts
            if run > n_pts // 2:  # the contour runs the other way round
                a, run = b, (a - b) % n_pts
            lo, hi = a + int(0.2 * run), a + int(math.ceil(0.8 * run))
            if hi - lo < 2:
                lines.append(None)
                continue
            c, u = _principal(pts[np.arange(lo, hi + 1) % n_pts])
            if float(u @ (out[(k + 1) % n] - out[k])) < 0:
                u = -u
            inward = np.array([-u[1], u[0]]) if clockwise else np.array([u[1], -u[0]])
            lines.append((c + 0.5 * (inward if bright_inside else -inward), u))
        new = out.copy()
        for k in range(n):
            l1, l2 = lines[(k - 1) % n], lines[k]
            if l1 is None or l2 is None:
                continue
            c = _intersect(l1, l2)
            if c is not None and np.all(c >= lo_box) and np.all(c <= hi_box):
                new[k] = c
        moved = float(np.max(np.hypot(*(new - out).T)))
        out = new
        if moved < 0.05:
            break
    return out


# --------------------------------------------------------------------------------------------
# Coarse corners, in contract order
# --------------------------------------------------------------------------------------------


def _coarse_corners(
    outer: Array, holes: list[Array], pad: LandingPadGeometry, shape: tuple[int, int],
    p: PadDetectionParams,
) -> tuple[Array | None, str]:
    """The 20 coarse corners (contract order) of one candidate pad region, or None + reason."""
    h_img, w_img = shape
    x, y, w, h = cv2.boundingRect(outer)
    m = p.border_margin_px
    if x <= m or y <= m or x + w >= w_img - m or y + h >= h_img - m:
        return None, "pad partly out of view (its outline touches the image border)"
    area = abs(cv2.contourArea(outer))
    quad = _polygon(outer, 4, convex_hull=True)
    if quad is None or not cv2.isContourConvex(quad.astype(np.float32).reshape(-1, 1, 2)):
        return None, "the dark region is not a square pad"
    quad_area = abs(_signed_area2(quad)) / 2.0
    quad = _side_lines_from_contour(outer, quad, bright_inside=False)
    if abs(quad_area - area) > p.area_tolerance * quad_area + cv2.arcLength(outer, True):
        return None, "the dark region is not a square pad (area mismatch: occluded?)"
    holes = [c for c in holes if abs(cv2.contourArea(c)) >= 4.0]  # not noise speckle
    if len(holes) < 2:
        return None, f"the pad shows {len(holes)} white feature(s), the H and the marker needed"
    holes = sorted(holes, key=lambda c: -abs(cv2.contourArea(c)))
    h_c, m_c = holes[0], holes[1]
    pad_m2 = pad.side_m ** 2
    h_ratio = abs(cv2.contourArea(h_c)) / quad_area
    m_ratio = abs(cv2.contourArea(m_c)) / quad_area
    h_model = abs(_signed_area2(pad.h_pad()[:, :2])) / 2.0 / pad_m2
    m_model = pad.marker_side_m ** 2 / pad_m2
    f = p.hole_ratio_factor
    if not (h_model / f <= h_ratio <= h_model * f):
        return None, f"the pad's largest white shape is not the H (area ratio {h_ratio:.3f})"
    if not (m_model / f <= m_ratio <= m_model * f * 1.5):
        return None, f"the pad's marker is missing or wrong (area ratio {m_ratio:.4f})"
    hv = _polygon(h_c, 12, convex_hull=False, accept=lambda V: bool(_h_shifts(_clockwise(V))))
    if hv is None:
        return None, "the H's outline is not a 12-gon with the H's convex/reflex pattern"
    hv = _clockwise(_side_lines_from_contour(h_c, hv, bright_inside=True))
    shifts = _h_shifts(hv)
    if not shifts:
        return None, "the H's outline has not the H's convex/reflex pattern"
    mv = _polygon(m_c, 4, convex_hull=True)
    if mv is None:
        return None, "the marker is not a quadrilateral"
    mv = _clockwise(_side_lines_from_contour(m_c, mv, bright_inside=True))
    model_h = pad.h_pad()[:, :2]
    centre = mv.mean(axis=0)
    scored = []
    for s in shifts:
        cand = np.roll(hv, -s, axis=0)
        H = _homography(model_h, cand)
        if H is None:
            continue
        m_pred = _apply(H, pad.marker_pad()[:, :2])
        err = float(np.hypot(*(m_pred.mean(axis=0) - centre)))
        scored.append((err, s, cand, H, m_pred))
    if not scored:
        return None, "the H's corners give no homography"
    scored.sort(key=lambda t: t[0])
    err, _, h_det, H, m_pred = scored[0]
    pad_px = math.sqrt(quad_area)
    other = scored[1][0] if len(scored) > 1 else math.inf
    # the half-turn alternative puts the marker on the far side of the pad
    if err > 0.15 * pad_px or err > 0.5 * other:
        return None, (f"the marker is not where the H puts it ({err:.1f} px off): "
                      "not this pad, or occluded")
    m_det, _ = _best_cyclic(m_pred, mv)
    b_det, b_err = _best_cyclic(_apply(H, pad.border_pad()[:, :2]), _clockwise(quad))
    if b_err > 0.25 * pad_px + 2.0:
        return None, f"the pad's border is not where the H puts it ({b_err:.1f} px off)"
    return np.vstack([b_det, h_det, m_det]), ""


# --------------------------------------------------------------------------------------------
# Sub-pixel refinement
# --------------------------------------------------------------------------------------------


def _segments(corners: Array) -> tuple[Array, Array]:
    """Start and end points (20, 2) of the pattern's 20 sides, polygon by polygon."""
    A, B = [], []
    for lo, hi in _POLYGONS:
        V = corners[lo:hi]
        A.append(V)
        B.append(np.roll(V, -1, axis=0))
    return np.vstack(A), np.vstack(B)


def _crossed(rect: Array, P: Array, Q: Array, per_segment: bool = False) -> Array:
    """(N,) True where any segment P[s] → Q[s] (S, 2) meets rectangle rect[n] = x0, y0, x1, y1
    ((N, S) per segment with `per_segment`).

    Separating-axis test: a segment misses an axis-aligned rectangle iff their bounding boxes
    are disjoint or all four rectangle corners lie strictly on one side of the segment's line.
    """
    x0, y0, x1, y1 = (rect[:, k:k + 1] for k in range(4))
    px, py, qx, qy = P[:, 0], P[:, 1], Q[:, 0], Q[:, 1]
    hit = ((np.maximum(px, qx) >= x0) & (np.minimum(px, qx) <= x1)
           & (np.maximum(py, qy) >= y0) & (np.minimum(py, qy) <= y1))
    dx, dy = qx - px, qy - py
    c = dx * py - dy * px  # side of (x, y): dx·y − dy·x − c
    f00 = dx * y0 - dy * x0 - c
    f01 = dx * y1 - dy * x0 - c
    f10 = dx * y0 - dy * x1 - c
    f11 = dx * y1 - dy * x1 - c
    lo = np.minimum(np.minimum(f00, f01), np.minimum(f10, f11))
    hi = np.maximum(np.maximum(f00, f01), np.maximum(f10, f11))
    out = hit & (lo <= 0.0) & (hi >= 0.0)
    return out if per_segment else np.any(out, axis=1)


def _principal(q: Array) -> tuple[Array, Array]:
    """Centroid and unit direction of largest spread of points q (N, 2), in closed form.

    The principal axis of the 2×2 scatter matrix is at ½·atan2(2 s_xy, s_xx − s_yy).
    """
    c = q.mean(axis=0)
    r = q - c
    sxx, syy, sxy = float(r[:, 0] @ r[:, 0]), float(r[:, 1] @ r[:, 1]), float(r[:, 0] @ r[:, 1])
    th = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    return c, np.array([math.cos(th), math.sin(th)])


def _median(a: Array) -> float:
    """Median of a small 1-D array (np.median's checks cost more than the work here)."""
    n = a.size
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, (k - 1, k))
    return 0.5 * float(part[k - 1] + part[k])


def _fit_line(pts: Array) -> tuple[Array, Array] | None:
    """Total-least-squares line (point, unit direction) with 4-robust-σ outliers dropped."""
    if len(pts) < 2:
        return None
    c, u = _principal(pts)
    for _ in range(2):
        r = (pts - c) @ np.array([-u[1], u[0]])
        dev = np.abs(r - _median(r))
        keep = dev <= max(4.0 * 1.4826 * _median(dev), 0.15)
        if keep.all() or keep.sum() < 2:
            break
        c, u = _principal(pts[keep])
        pts = pts[keep]
    return c, u


def _intersect(l1: tuple[Array, Array], l2: tuple[Array, Array]) -> Array | None:
    """Intersection of two lines given as (point, unit direction); None if parallel."""
    (c1, u1), (c2, u2) = l1, l2
    det = float(u1[1] * u2[0] - u1[0] * u2[1])
    if abs(det) < 1e-9:
        return None
    dx, dy = float(c2[0] - c1[0]), float(c2[1] - c1[1])
    s = (dy * u2[0] - dx * u2[1]) / det
    return c1 + s * u1


def _windows(grey: Array, A: Array, B: Array, half: int,
             margin: float) -> tuple[Array, Array, Array, Array, Array]:
    """The clean windows across all 20 sides at once.

    Side s runs A[s] → B[s]; along its major axis every pixel column (row, if steep) between
    its ends gets a window of 2·half + 1 pixels across the side, centred on it. A window is
    clean if it lies in the image and no other side crosses it (its rectangle grown by
    `margin`). Returns, per clean window: side, major index, first minor index, and its
    pixel values (N, 2·half + 1); and per side whether it is steep (20,).
    """
    h_img, w_img = grey.shape
    D = B - A
    steep = np.abs(D[:, 1]) > np.abs(D[:, 0])
    ax = steep.astype(np.intp)  # the major axis of each side
    sides = np.arange(len(A))
    a_maj, b_maj, a_min = A[sides, ax], B[sides, ax], A[sides, 1 - ax]
    d_maj, d_min = D[sides, ax], D[sides, 1 - ax]
    first = np.ceil(np.minimum(a_maj, b_maj) + 0.5).astype(np.intp)
    last = np.floor(np.maximum(a_maj, b_maj) - 0.5).astype(np.intp)
    count = np.maximum(last - first + 1, 0)
    side = np.repeat(sides, count)
    major = np.arange(side.size) - np.repeat(np.cumsum(count) - count, count) + first[side]
    slope = d_min / np.where(d_maj == 0, 1.0, d_maj)
    start = np.rint(a_min[side] + (major - a_maj[side]) * slope[side]).astype(np.intp) - half
    stop = start + 2 * half
    st = steep[side]
    lim_maj = np.where(st, h_img, w_img)
    lim_min = np.where(st, w_img, h_img)
    inside = (start >= 0) & (stop < lim_min) & (major >= 0) & (major < lim_maj)
    mj0, mj1 = major - 0.5 - margin, major + 0.5 + margin
    mn0, mn1 = start - 0.5 - margin, stop + 0.5 + margin
    rect = np.column_stack([np.where(st, mn0, mj0), np.where(st, mj0, mn0),
                            np.where(st, mn1, mj1), np.where(st, mj1, mn1)])
    hit = _crossed(rect, A, B, per_segment=True)
    hit[np.arange(side.size), side] = False  # a window always crosses its own side
    keep = inside & ~hit.any(axis=1)
    side, major, start, st = side[keep], major[keep], start[keep], st[keep]
    minor = start[:, None] + np.arange(2 * half + 1)[None, :]
    rows = np.where(st[:, None], major[:, None], minor)
    cols = np.where(st[:, None], minor, major[:, None])
    return side, major, start, grey[rows, cols].astype(np.float64), steep


def _refine(grey: Array, corners: Array, pad: LandingPadGeometry, p: PadDetectionParams,
            margin: float) -> tuple[Array | None, str, tuple[int, ...]]:
    """One refinement pass: new corners from lines fitted to edge-sum samples of each side."""
    A, B = _segments(corners)
    # pixels per metre at the pad's most foreshortened side, and the window from the clearance
    side_px = np.hypot(*(B[BORDER] - A[BORDER]).T)
    scale = float(side_px.min()) / pad.side_m
    gap_px = min(pad.clearance_m(), pad.stroke_m / 2.0) * scale
    half = int(min(p.max_window_half, max(p.min_window_half, math.floor(gap_px - 0.5 - margin))))
    side, major, start, values, steep = _windows(grey, A, B, half, margin)
    counts = tuple(int(c) for c in np.bincount(side, minlength=N_FEATURES))
    needed = range(MARKER.start)  # the border's and the H's sides; the marker's are optional
    short = [s for s in needed if counts[s] < p.min_samples]
    if short:
        s = short[0]
        return None, (f"side {s} of the pad has {counts[s]} clean edge sample(s), "
                      f"{p.min_samples} needed: the pad is too small or blurred"), counts
    with_marker = min(counts[MARKER]) >= p.min_marker_samples
    n_used = N_FEATURES if with_marker else MARKER.start
    used = side < n_used
    side, major, start, values = side[used], major[used], start[used], values[used]
    # the bright surface's side of each window: clockwise on screen (y down) the inside of a
    # polygon is to the right of its sides; the pad (border) is dark inside, H/marker bright
    D = B - A
    inward = np.column_stack([-D[:, 1], D[:, 0]])
    bright_dir = np.where((np.arange(N_FEATURES) < BORDER.stop)[:, None], -inward, inward)
    bright_last = bright_dir[np.arange(N_FEATURES), 1 - steep.astype(np.intp)] > 0
    bl = bright_last[side]
    lo_end, hi_end = values[:, 0], values[:, -1]
    dark = float(np.median(np.where(bl, lo_end, hi_end)))
    bright_end = np.where(bl, hi_end, lo_end)
    on_border = side < BORDER.stop
    levels = []
    for mask, what in ((on_border, "ground"), (~on_border, "H")):
        level = float(np.median(bright_end[mask]))
        if level - dark < p.min_contrast / 2.0:
            return None, f"too little contrast between the pad and the {what}", counts
        levels.append(level)
    bright = np.where(on_border, levels[0], levels[1])
    L = ((values - dark) / (bright - dark)[:, None]).sum(axis=1)  # bright length in window
    n = values.shape[1]
    pos = np.where(bl, start - 0.5 + n - L, start - 0.5 + L)
    st = steep[side]
    pts = np.column_stack([np.where(st, pos, major), np.where(st, major, pos)])
    order = np.argsort(side, kind="stable")
    groups = np.split(pts[order], np.cumsum(np.bincount(side, minlength=n_used))[:-1])
    lines = []
    for s, g in enumerate(groups):
        line = _fit_line(g)
        if line is None:
            return None, f"side {s} of the pad gives no line", counts
        lines.append(line)
    new = np.full_like(corners, np.nan)
    for lo, hi in _POLYGONS[: 3 if with_marker else 2]:
        m = hi - lo
        for k in range(m):
            c = _intersect(lines[lo + (k - 1) % m], lines[lo + k])
            if c is None:
                return None, f"corner {lo + k}: its two sides are parallel", counts
            new[lo + k] = c
    return new, "", counts


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def detect_pad(
    image: Array, pad: LandingPadGeometry | None = None, params: PadDetectionParams | None = None
) -> PadDetection:
    """The pad's 20 corners (pixels, contract order of protocol.landing_pad) in one image.

    The marker's four corners are NaN when the marker is too small to measure (its sides
    are 0.08 m: beyond ~4–5 m with the default camera); the border's and the H's are always
    there when the pad is found.
    """
    pad = LandingPadGeometry() if pad is None else pad
    p = _DEFAULT_PARAMS if params is None else params
    try:
        return _detect(image, pad, p)
    except cv2.error as exc:  # odd input OpenCV refuses: a reason, never an exception
        return _not_found(f"OpenCV refused the image ({exc.err or exc})")


def _detect(image: Array, pad: LandingPadGeometry, p: PadDetectionParams) -> PadDetection:
    grey, why = _as_grey(image)
    if grey is None:
        return _not_found(why)
    lo, hi = int(grey.min()), int(grey.max())
    if hi - lo < p.min_contrast:
        return _not_found(f"no contrast in the image (grey {lo}–{hi}): no pad in view")
    thr, dark = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    contours, hier = cv2.findContours(dark, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hier is None:
        return _not_found("no dark region in the image: no pad in view", thr)
    hier = hier[0]
    outers = [i for i in range(len(contours)) if hier[i][3] < 0
              and abs(cv2.contourArea(contours[i])) >= p.min_pad_area_px]
    if not outers:
        return _not_found("no dark region large enough to be the pad: no pad in view, "
                          "or too far", thr)
    outers.sort(key=lambda i: -abs(cv2.contourArea(contours[i])))
    first_reason = ""
    for i in outers[:4]:
        holes = []
        j = hier[i][2]
        while j >= 0:
            holes.append(contours[j])
            j = hier[j][0]
        coarse, why = _coarse_corners(contours[i], holes, pad, grey.shape, p)
        if coarse is None:
            first_reason = first_reason or why
            continue
        corners, why, counts = _refine(grey, coarse, pad, p, margin=0.6)
        if corners is not None:
            start = np.where(np.isfinite(corners), corners, coarse)
            corners2, why2, counts2 = _refine(grey, start, pad, p, margin=0.3)
            if corners2 is not None:
                corners, counts = corners2, counts2
            else:
                why = why2
        if corners is None:
            return PadDetection(None, f"not found: {why}", coarse, thr, counts)
        shift = float(np.nanmax(np.hypot(*(corners - coarse).T)))
        if shift > p.max_refine_shift_px:
            return PadDetection(None, f"not found: sub-pixel refinement moved a corner "
                                f"{shift:.1f} px (blur or clutter)", coarse, thr, counts)
        return PadDetection(corners, "found", coarse, thr, counts)
    return _not_found(first_reason, thr)


@dataclass(frozen=True)
class PadCorrespondence:
    """Matched pad corners of the reference and current images (pixels), by feature index.

    `rms_homography_px`: RMS distance of the current corners to the homography fitted from
    the reference ones (a consistency check: ~ the corner noise when the match is right).
    """

    x_ref_px: Array | None
    x_cur_px: Array | None
    ids: Array | None
    reason: str
    rms_homography_px: float = math.nan

    @property
    def found(self) -> bool:
        """True when the two images share at least four matched corners."""
        return self.ids is not None


def correspond(reference: PadDetection, current: PadDetection) -> PadCorrespondence:
    """Match the current detection's corners to the reference image's (§6.1's frame 0)."""
    for name, det in (("reference", reference), ("current", current)):
        if not det.found:
            return PadCorrespondence(None, None, None, f"not found: the {name} image has no "
                                     f"pad ({det.reason})")
    ref = np.asarray(reference.corners_px, float)
    cur = np.asarray(current.corners_px, float)
    ids = np.flatnonzero(np.all(np.isfinite(ref), axis=1) & np.all(np.isfinite(cur), axis=1))
    if ids.size < 4:
        return PadCorrespondence(None, None, None, "not found: fewer than 4 common corners")
    H = _homography(ref[ids], cur[ids])
    rms = math.nan
    if H is not None:
        rms = float(np.sqrt(np.mean(np.sum((_apply(H, ref[ids]) - cur[ids]) ** 2, axis=1))))
    return PadCorrespondence(ref[ids], cur[ids], ids, "found", rms)


def to_calibrated(points_px: Array, K: Array, dist: Array | None = None) -> Array:
    """Pixel coordinates (m, 2) → calibrated image points on the unit focal plane (seed eq. 2.5).

    cv2.undistortPoints (no new camera matrix): x = K⁻¹[u, v, 1] with the lens model removed.
    """
    P = np.asarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
    d = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
    return cv2.undistortPoints(P, np.asarray(K, dtype=np.float64), d).reshape(-1, 2)


def image_velocities(
    previous_px: Array, current_px: Array, dt_s: float, K: Array, dist: Array | None = None
) -> tuple[Array, Array]:
    """(x, ẋ): calibrated corners at the mid-time and their velocities (1/s), seed §3.2.

    The displacement over the frame time is the velocity at the middle of the interval to
    second order, so the points are returned there too: (x_prev + x_cur)/2. Rows with a NaN
    corner (a marker not measured in one of the frames) come out NaN.
    """
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s (the frame time) must be > 0, got {dt_s}")
    x0 = to_calibrated(previous_px, K, dist)
    x1 = to_calibrated(current_px, K, dist)
    return 0.5 * (x0 + x1), (x1 - x0) / dt_s


def track_corners(
    previous_grey: Array, current_grey: Array, previous_px: Array, win_px: int = 11,
    levels: int = 3,
) -> tuple[Array, Array]:
    """Pyramidal Lucas–Kanade tracking of corners into the next frame: (positions, ok mask).

    The optical-flow route to image velocities (the seed's real-time feature tracker); the
    pad's corners are the kind of point LK tracks well (gradients in two directions).
    """
    p0 = np.asarray(previous_px, dtype=np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-3)
    p1, status, _ = cv2.calcOpticalFlowPyrLK(previous_grey, current_grey, p0, None,
                                             winSize=(win_px, win_px), maxLevel=levels,
                                             criteria=crit)
    return p1.reshape(-1, 2).astype(np.float64), status.reshape(-1).astype(bool)


__all__ = [
    "PadCorrespondence", "PadDetection", "PadDetectionParams", "correspond", "detect_pad",
    "image_velocities", "to_calibrated", "track_corners",
]
