"""Find the experiment's target — a red rectangle holding a white one — and its 8 vertices.

Seed 000, section VII: "a red rectangle containing a smaller white rectangle ... the vertices
of both rectangles are the key points". The ground station needs them to sub-pixel accuracy:
a 0.1 px error at f = 300 px and a 12 cm baseline is ~6 mm of depth at 1.4 m.

Pipeline (each step says why):

1. **Colour segmentation** in HSV, red at both ends of the hue circle (OpenCV's HSV_FULL hue
   0–255 with the top bit flipped puts red in one interval), saturation and value thresholds
   so white, grey and black never pass. Done on a 2× area-downsampled copy (4× fewer pixels;
   the mask only has to find the target) unless the target is small, when it is redone at
   full resolution around it.
2. **Contours with hierarchy** (RETR_CCOMP): the largest outer red contour and its largest
   hole (the white inner rectangle). A red region touching the border is "partly out of
   view"; a red region without a hole is "inner rectangle missing (occluded?)".
3. **Polygon fit**: convex hull → approxPolyDP to exactly 4 corners, convexity and an area
   check (a partly occluded rectangle is not a quadrilateral of the contour's area); then a
   line through the middle of each side's contour points, intersected with its neighbours,
   gives coarse corners good to ~1–2.5 px.
4. **Sub-pixel refinement** of every side. The renderer — and a real sensor — integrates the
   scene over each pixel's area, so along any image column the sum of the normalised
   intensities across a straight edge equals the length of the column lying on one side of
   it: that sum *is* the sub-pixel edge position, with no model of the blur profile and no
   bias from where the pixel grid falls (unlike a 50 % crossing or cornerSubPix), wherever in
   the window the edge lies. Each side gets one such estimate per column (row, for steep
   sides) in an 11-px window across the coarse edge, away from the corners; the plateau
   levels are the side's mean window-end values (samples whose own ends disagree — an
   occluder, clutter — are dropped); a second pass re-centres the windows only when needed.
   Per side a line is fitted to the middle half of the samples, then every sample within 4
   robust σ is taken back (occluders sit mostly at corners and bend a run of samples at one
   end); adjacent lines are intersected. A side measured along less than half its length
   rejects the frame ("partly occluded"). With a lens model the edge samples are undistorted
   before the line fit and the corners distorted back, so the output is always raw pixel
   coordinates.
5. **Order**: per rectangle TL, TR, BR, BL in the image (clockwise on screen from the corner
   nearest the top-left), outer first; the inner rectangle's cyclic order is the rotation
   that best matches the outer one. For an upright view this is the contract order of
   protocol.target (the board faces the cameras, image x = target X, image y = −target Y).

Never raises on odd input (grey, black, all red, tiny, wrong dtype): returns "not found: …".

Speed (a stereo pair every 55 ms, on one core, in Python): `detect_target_vertices_many`
detects several images in one call — the sub-pixel refinement of all of them is one set of
array operations on a table of sides × samples (padded to the longest side), so a pair costs
far less than two single images; and a *search box* (where the target was last seen,
`search_box`) limits the segmentation of step 1 to that box, snapped to even pixels so that
its half-resolution mask is exactly the whole mask's cut-out — the result is the whole
image's, and the whole image is searched whenever the box does not hold the complete target.
Small per-quad and per-side work is plain Python on lists (numpy's per-call overhead
dominates on 4–16 values); the contour moments are exact integer sums.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class DetectionParams:
    """Thresholds of the detector (defaults suit the project's renderer and webcams).

    min_saturation, min_value: HSV thresholds (0–255) a pixel needs to count as red.
    hue_half_width: half-width of the red hue band, in HSV_FULL units (256 = 360°).
    min_area_px: smallest outer red contour (full-resolution px²) considered a target.
    min_hole_fraction: smallest hole area, as a fraction of the outer contour's area.
    area_tolerance: largest relative mismatch between a contour's area and its 4-gon's.
    window_half: half-height (px) of the refinement window across an edge.
    min_contrast: smallest grey-level step (G + B channels) across an edge.
    min_edge_fraction: smallest fraction of each side's samples that must measure the edge
        cleanly (less means the target is partly occluded).
    """

    min_saturation: int = 80
    min_value: int = 40
    hue_half_width: int = 14
    min_area_px: float = 60.0
    min_hole_fraction: float = 0.04
    area_tolerance: float = 0.12
    window_half: int = 4
    min_contrast: float = 60.0
    min_edge_fraction: float = 0.5


_DEFAULT_PARAMS = DetectionParams()


@dataclass(frozen=True)
class DetectionResult:
    """The 8 vertices (8, 2) float64 in contract order, or None with the reason."""

    vertices_px: Array | None
    reason: str

    @property
    def found(self) -> bool:
        """True when the 8 vertices were found."""
        return self.vertices_px is not None


def _not_found(why: str) -> DetectionResult:
    return DetectionResult(vertices_px=None, reason=f"not found: {why}")


# --------------------------------------------------------------------------------------------
# Segmentation and coarse quadrilaterals
# --------------------------------------------------------------------------------------------


def _red_mask(img: Array, p: DetectionParams) -> Array:
    """Binary mask (uint8 0/255) of red pixels: HSV_FULL hue near 0 ≡ 256, S and V high."""
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV_FULL)
    hsv = cv2.bitwise_xor(hsv, (128, 0, 0, 0))  # hue + 128 (mod 256): red is now near 128
    lo = (128 - p.hue_half_width, p.min_saturation, p.min_value)
    hi = (128 + p.hue_half_width, 255, 255)
    return cv2.inRange(hsv, lo, hi)


def _quad_from_contour(contour: Array, p: DetectionParams) -> Array | None:
    """4 corners (4, 2) int32 of a contour that is a convex quadrilateral, else None.

    The corners are points of the contour itself (approxPolyDP keeps hull points, and hull
    points are contour points).
    """
    area = abs(cv2.contourArea(contour))
    if area <= 0:
        return None
    hull = cv2.convexHull(contour)
    peri = cv2.arcLength(hull, True)
    for eps in (0.01, 0.02, 0.03, 0.05, 0.08):
        approx = cv2.approxPolyDP(hull, eps * peri, True)
        if len(approx) == 4:
            break
    else:
        return None
    if not cv2.isContourConvex(approx):
        return None
    quad_area = abs(cv2.contourArea(approx))
    # Allowed mismatch: a fraction of the area plus a 1-px band along the perimeter (the
    # contour runs through boundary pixels; corners get cut at mask resolution).
    if abs(quad_area - area) > p.area_tolerance * max(quad_area, area) + peri:
        return None
    return approx.reshape(4, 2)


def _fit_quad_sides(contour: Array, quad: Array, towards_centre: bool) -> list[list[float]] | None:
    """Corners of `quad` (4, 2) re-estimated from lines fitted to the integer `contour`.

    approxPolyDP's vertices are contour points, which cut corners by a pixel or more; a
    total-least-squares line through the middle 60 % of each side's run of contour points
    (moments of all four runs in one pass), moved half a pixel off the red region (contour
    points are the centres of the red boundary pixels, the edge runs along their outer side),
    and intersected with its neighbours, gives the corners to about half a mask pixel.
    `towards_centre`: the red region lies outside this quad (the hole), so "off the red" is
    towards the centre.

    `contour` (N, 1, 2) and `quad` (4, 2) are OpenCV's int32 points. The run moments are
    integer sums, exact in int64. Returns the 4 corners as [x, y] lists, or None.
    """
    n_pts = contour.shape[0]
    # Index of each corner on the contour: its first occurrence (the corners are contour
    # points — approxPolyDP keeps hull points, which are contour points — so the nearest point
    # in L1 is only a fallback). An int32 point (x, y) read as one int64 is a unique key.
    key = contour.reshape(n_pts, 2).view(np.int64).ravel()
    qkey = np.ascontiguousarray(quad, dtype=np.int32).view(np.int64).ravel()
    idx_a = (key == qkey[:, None]).argmax(axis=1)
    if not bool((key[idx_a] == qkey).all()):
        pts = contour.reshape(n_pts, 2)
        idx_a = np.abs(pts[:, None, :] - quad[None, :, :]).sum(axis=2).argmin(axis=0)
    idx = idx_a.tolist()
    lo_hi = []
    for k in range(4):
        a, b = idx[k], idx[(k + 1) % 4]
        n = (b - a) % n_pts
        if n > n_pts // 2:  # the contour runs the other way round
            a, n = b, (a - b) % n_pts
        lo, hi = a + int(0.2 * n), a + int(math.ceil(0.8 * n))
        if hi - lo < 3:
            return None
        lo_hi += (lo, hi)
    # x, y, x², y², xy over the contour twice over (a run may wrap round); reduceat sums
    # every run [lo, hi) at the even positions.
    X = np.empty((5, 2 * n_pts), dtype=np.int64)
    xy = contour.reshape(n_pts, 2).T
    X[:2, :n_pts] = xy
    X[:2, n_pts:] = xy
    np.multiply(X[:2], X[:2], out=X[2:4])
    np.multiply(X[0], X[1], out=X[4])
    mom = np.add.reduceat(X, lo_hi, axis=1)[:, ::2].T.tolist()  # per side: Σx, Σy, Σx², …
    q = quad.tolist()
    cx = sum(x for x, _ in q) / 4.0
    cy = sum(y for _, y in q) / 4.0
    sign_away = 1.0 if towards_centre else -1.0
    lines = []
    for k, (sx, sy, sxx, syy, sxy) in enumerate(mom):
        n = float(lo_hi[2 * k + 1] - lo_hi[2 * k])
        mx, my = sx / n, sy / n
        cxx, cyy, cxy = sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my
        theta = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)  # direction of largest spread
        nx, ny = -math.sin(theta), math.cos(theta)
        off = -(nx * mx + ny * my)
        centre_side = 1.0 if nx * cx + ny * cy + off > 0 else -1.0
        lines.append((nx, ny, off - 0.5 * centre_side * sign_away))
    out = []
    for k in range(4):
        a1, b1, c1 = lines[(k - 1) % 4]
        a2, b2, c2 = lines[k]
        w = a1 * b2 - b1 * a2
        if abs(w) < 1e-9:
            return None
        x, y = (b1 * c2 - c1 * b2) / w, (c1 * a2 - a1 * c2) / w
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        qx, qy = q[k]
        if abs(x - qx) > 3.0 or abs(y - qy) > 3.0:
            return None
        out.append([x, y])
    return out


@dataclass(frozen=True)
class _Coarse:
    outer: list[list[float]]  # 4 × [x, y] full-resolution pixels, image order TL, TR, BR, BL
    inner: list[list[float]]
    band: float  # _band_inside(inner, outer): the red band's narrowest width (px)


class _LeavesBox(Exception):
    """The red region reaches the edge of a search box: the box says nothing about it."""


def _coarse_quads(
    mask: Array, scale: int, offset: tuple[int, int], full_size: tuple[int, int],
    p: DetectionParams, box_at: tuple[int, int] | None = None,
) -> _Coarse | str:
    """The target's two quadrilaterals from a red mask, or the reason they are not there.

    `mask` pixel (i, j) at `scale` covers full-resolution pixels whose centre is at
    scale·(i, j) + (scale − 1)/2 + offset. `box_at`: the mask is a search box cut from the
    image's mask at this (column, row) of it; contours are then traced in the image mask's
    coordinates (so every result is exactly the whole mask's), and a largest red region that
    reaches the box's edge raises _LeavesBox (it may continue outside, where the box cannot
    see).
    """
    bx, by = (0, 0) if box_at is None else box_at
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE,
                                           offset=(bx, by))
    if hierarchy is None or len(contours) == 0:
        return "no red region"
    hier = hierarchy[0].tolist()
    s2 = float(scale * scale)
    best, best_area = -1, 0.0
    for i, node in enumerate(hier):
        if node[3] != -1:
            continue
        a = abs(cv2.contourArea(contours[i])) * s2
        if a > best_area:
            best, best_area = i, a
    if best < 0 or best_area < p.min_area_px:
        return "no red region large enough"
    outer_c = contours[best]
    x, y, w, h = cv2.boundingRect(outer_c)
    x, y = x - bx, y - by
    mh, mw = mask.shape[:2]
    W, H = full_size
    ox, oy = offset
    if box_at is not None and (x <= 0 or y <= 0 or x + w >= mw or y + h >= mh):
        raise _LeavesBox
    touches = (x <= 0 and ox <= 0) or (y <= 0 and oy <= 0) or (
        x + w >= mw and ox + scale * mw >= W) or (y + h >= mh and oy + scale * mh >= H)
    if touches:
        return "red region touches the image border (target partly out of view)"
    child = hier[best][2]
    hole, hole_area = -1, 0.0
    while child != -1:
        a = abs(cv2.contourArea(contours[child])) * s2
        if a > hole_area:
            hole, hole_area = child, a
        child = hier[child][0]
    if hole < 0 or hole_area < p.min_hole_fraction * best_area:
        return "inner white rectangle missing (occluded?)"
    q_out = _quad_from_contour(outer_c, p)
    if q_out is None:
        return "red region is not a quadrilateral (occluded or not the target)"
    q_in = _quad_from_contour(contours[hole], p)
    if q_in is None:
        return "inner white rectangle is not a quadrilateral (occluded?)"
    f_out = _fit_quad_sides(outer_c, q_out, False)
    f_in = _fit_quad_sides(contours[hole], q_in, True)
    sx, sy = ox + (scale - 1) / 2.0, oy + (scale - 1) / 2.0
    outer = [[qx * scale + sx, qy * scale + sy]
             for qx, qy in (q_out.tolist() if f_out is None else f_out)]
    inner = [[qx * scale + sx, qy * scale + sy]
             for qx, qy in (q_in.tolist() if f_in is None else f_in)]
    outer = _order_tl_tr_br_bl(outer)
    inner = _match_cyclic_order(outer, _order_tl_tr_br_bl(inner))
    band = _band_inside(inner, outer)
    if band is None:
        return "inner rectangle is not inside the red one"
    return _Coarse(outer=outer, inner=inner, band=band)


def _order_tl_tr_br_bl(pts: list[list[float]]) -> list[list[float]]:
    """Corners clockwise on screen (y down), starting from the one nearest the top-left."""
    cx = sum(p[0] for p in pts) / 4.0
    cy = sum(p[1] for p in pts) / 4.0
    pts = sorted(pts, key=lambda p: math.atan2(p[1] - cy, p[0] - cx))
    start = min(range(4), key=lambda i: pts[i][0] + pts[i][1])
    return pts[start:] + pts[:start]


def _match_cyclic_order(outer: list[list[float]], inner: list[list[float]]) -> list[list[float]]:
    """The cyclic rotation of `inner` (already clockwise) whose corners best match `outer`'s
    directions from the centre — keeps outer and inner consistent under roll."""
    def unit_dirs(q: list[list[float]]) -> list[tuple[float, float]]:
        cx = (q[0][0] + q[1][0] + q[2][0] + q[3][0]) / 4.0
        cy = (q[0][1] + q[1][1] + q[2][1] + q[3][1]) / 4.0
        out = []
        for x, y in q:
            n = math.hypot(x - cx, y - cy) or 1e-12
            out.append(((x - cx) / n, (y - cy) / n))
        return out

    o, i = unit_dirs(outer), unit_dirs(inner)
    best, best_score = 0, -math.inf
    for k in range(4):
        score = 0.0
        for j in range(4):
            ox, oy = o[j]
            ix, iy = i[(j + k) % 4]
            score += ox * ix + oy * iy
        if score > best_score:
            best, best_score = k, score
    return inner[best:] + inner[:best]


def _band_inside(inner: list[list[float]], outer: list[list[float]]) -> float | None:
    """The red band's width — the smallest distance from an inner corner to an outer side's
    line — or None unless every corner of `inner` lies strictly inside the convex `outer`."""
    best = math.inf
    pos = neg = False
    for k in range(4):
        (ax, ay), (bx, by) = outer[k], outer[(k + 1) % 4]
        dx, dy = bx - ax, by - ay
        n = math.hypot(dx, dy) or 1e-9
        for x, y in inner:
            cr = dx * (y - ay) - dy * (x - ax)  # which side of the line; |cr|/n the distance
            if cr > 0:
                pos = True
            elif cr < 0:
                neg = True
            else:
                return None
            d = abs(cr) / n
            if d < best:
                best = d
    return best if pos != neg else None


def _coarse_target(img: Array, p: DetectionParams,
                   box: tuple[int, int, int, int] | None = None) -> _Coarse | str:
    """Segmentation and coarse quads of a checked image (steps 1–3 of the module notes).

    `box` (x0, y0, x1, y1), optional: where the target was last seen. The half-resolution
    mask is then made only inside the box (snapped to even pixels, so its 2 × 2 blocks are
    the full mask's and everything inside is exactly what the whole image would give); the
    whole image is searched when the box does not hold the complete red region with its hole,
    a quadrilateral outline and the inner one (any failure in the box falls back to it, so a
    "not found" reason always comes from the whole image). Red regions outside the box are
    not looked at while the target is found inside it.
    """
    H, W = img.shape[:2]
    if W >= 64 and H >= 64:
        coarse: _Coarse | str | None = None
        if box is not None and W % 2 == 0 and H % 2 == 0:
            x0, y0 = max(box[0] & ~1, 0), max(box[1] & ~1, 0)
            x1, y1 = min((box[2] + 1) & ~1, W), min((box[3] + 1) & ~1, H)
            if x1 - x0 >= 16 and y1 - y0 >= 16:
                small = cv2.resize(img[y0:y1, x0:x1], ((x1 - x0) // 2, (y1 - y0) // 2),
                                   interpolation=cv2.INTER_AREA)
                try:
                    coarse = _coarse_quads(_red_mask(small, p), 2, (0, 0), (W, H), p,
                                           box_at=(x0 // 2, y0 // 2))
                except _LeavesBox:
                    coarse = None
                if isinstance(coarse, str):
                    coarse = None
        if coarse is None:
            small = cv2.resize(img, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
            coarse = _coarse_quads(_red_mask(small, p), 2, (0, 0), (W, H), p)
        if isinstance(coarse, _Coarse) and coarse.band < 12.0:
            coarse = _full_res_roi(img, coarse, p)
        return coarse
    return _coarse_quads(_red_mask(img, p), 1, (0, 0), (W, H), p)


def search_box(vertices_px: Array, image_size: tuple[int, int],
               margin_px: float = 16.0, margin_frac: float = 0.1) -> tuple[int, int, int, int]:
    """A search box (x0, y0, x1, y1) for the next frame around a target found at
    `vertices_px` (8, 2): their bounding box grown by margin_px + margin_frac × its size
    (the target moves little between frames), clipped to the image (width, height)."""
    xs, ys = vertices_px[:, 0], vertices_px[:, 1]
    lo_x, hi_x, lo_y, hi_y = float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max())
    m = margin_px + margin_frac * max(hi_x - lo_x, hi_y - lo_y)
    W, H = image_size
    return (max(int(math.floor(lo_x - m)), 0), max(int(math.floor(lo_y - m)), 0),
            min(int(math.ceil(hi_x + m)) + 1, W), min(int(math.ceil(hi_y + m)) + 1, H))


def _full_res_roi(img: Array, coarse: _Coarse, p: DetectionParams) -> _Coarse | str:
    """Coarse quads again, at full resolution in a box around a small target."""
    H, W = img.shape[:2]
    xs = [c[0] for c in coarse.outer]
    ys = [c[1] for c in coarse.outer]
    x0 = max(math.floor(min(xs)) - 8, 0)
    y0 = max(math.floor(min(ys)) - 8, 0)
    x1 = min(math.ceil(max(xs)) + 9, W)
    y1 = min(math.ceil(max(ys)) + 9, H)
    roi = np.ascontiguousarray(img[y0:y1, x0:x1])
    return _coarse_quads(_red_mask(roi, p), 1, (x0, y0), (W, H), p)


# --------------------------------------------------------------------------------------------
# Sub-pixel refinement (all images of a call at once: one set of array operations)
# --------------------------------------------------------------------------------------------

_TOO_SMALL = "target too small in the image to refine its corners"
_NO_CONVERGENCE = "corner refinement did not converge"


@dataclass
class _Job:
    """One image's refinement input."""

    img: Array
    coarse: _Coarse
    K: Array | None
    D: Array | None


def _side_layout(job: _Job, margin_frac: float = 0.12) -> list[tuple] | None:
    """Per-side sampling of the 8 sides (4 outer, 4 inner), or None if one is too short.

    Side k runs from corner k to corner k + 1 of its quad. It is *horizontal* when
    |dx| ≥ |dy|: sampled at integer columns u (the major axis), the edge position is measured
    along the rows v (the minor axis); otherwise the roles swap. The chord through the coarse
    corners, v = a + b·u, centres the windows. Samples stay a margin away from the corners:
    max(12 % of the side, margin_min), margin_min = 5 px (the coarse corners' error, ≤ ~2.5 px,
    plus a blurred ramp), less on a small target (¼ of its shortest side, ≥ 2 px), whose
    coarse corners come from a full-resolution mask (≤ ~1 px). Per-side scalars are plain
    Python: on 8 values numpy's call overhead, not arithmetic, is the cost.

    Returns per side (horizontal, chord_a, chord_b, first u, sample count).
    """
    c = job.coarse.outer + job.coarse.inner
    ends = [(c[k], c[(k + 1) % 4 + (k // 4) * 4]) for k in range(8)]
    shortest = min(math.hypot(bx - ax, by - ay) for (ax, ay), (bx, by) in ends)
    margin_min = min(5.0, max(2.0, 0.25 * shortest))
    out = []
    for (ax, ay), (bx, by) in ends:
        h = abs(bx - ax) >= abs(by - ay)
        ua, ub, va, vb = (ax, bx, ay, by) if h else (ay, by, ax, bx)
        du = ub - ua
        slope = (vb - va) / du if abs(du) > 1e-9 else 0.0
        lo, hi = (ua, ub) if ua <= ub else (ub, ua)
        m = margin_frac * (hi - lo)
        if m < margin_min:
            m = margin_min
        f, last = math.ceil(lo + m), math.floor(hi - m)
        n = last - f + 1
        if n < 3:
            return None
        out.append((h, va - slope * ua, slope, f, n))
    return out


class _Samples:
    """Edge samples of a group of images refined together (same window half-height h).

    Laid out as a table: one row per side (8 per image, in image order), one column per
    sample along the side, padded to the longest side (`slot` marks the real samples). Every
    per-side quantity then broadcasts along its row — no per-sample gathers — and per-side
    sums are row sums. The window geometry is computed once here.
    """

    def __init__(self, jobs: list[_Job], layouts: list[list[tuple]], h: int) -> None:
        self.jobs = jobs
        self.h = h
        hz: list[bool] = []
        cols: list[tuple[float, ...]] = []  # per side, the columns of `side` below
        for job, lay in zip(jobs, layouts, strict=True):
            H, W = job.img.shape[:2]
            for horiz, a, b, f, n in lay:
                hz.append(horiz)
                # Flat index of pixel (x, y), B channel: (y·W + x)·3. Horizontal sides:
                # x = u, y = v; vertical: x = v, y = u. Minor-axis stride sv, major-axis su.
                sv, su = (3 * W, 3) if horiz else (3, 3 * W)
                lim_v, lim_u = (H, W) if horiz else (W, H)
                cols.append((a, b, f, sv, su, lim_v - h, lim_u, n))
        side = np.array(cols)  # (n_sides, 8)
        count = side[:, 7:8]
        j = np.arange(int(count.max()), dtype=np.float64)
        self.n_sides = len(cols)
        self.horizontal = hz
        self.count = count  # (n_sides, 1)
        self.slot = j < count  # (n_sides, L): real samples
        # Integer-valued major-axis coordinate of each sample; the padding repeats the side's
        # first sample (a harmless window position, never counted).
        u = np.where(self.slot, side[:, 2:3] + j, side[:, 2:3])
        self.u = u
        self.centre0 = side[:, 0:1] + side[:, 1:2] * u
        self.sv = side[:, 3:4].astype(np.intp)
        self.u_su = (u * side[:, 4:5]).astype(np.intp)
        self.limv_h = side[:, 5:6]
        self.u_ok = (u >= 0) & (u < side[:, 6:7])
        self.offsets = np.arange(-h, h + 1, dtype=np.intp)[:, None, None] * self.sv
        self.flats = [job.img.reshape(-1) for job in jobs]
        self.flats1 = [f[1:] for f in self.flats]  # G channel at the B channel's index
        self.image_rows = [slice(8 * k, 8 * k + 8) for k in range(len(jobs))]
        # For the robust line fits: position along the side (0 … 1).
        self.pos_in_side = j / count

    def measure(self, centre: Array, min_contrast: float) -> tuple[Array, Array]:
        """One sub-pixel edge estimate per sample (area method), and a validity mask.

        For sample k of a side, pixels at (u_k, round(centre_k) + w), w = −h … h, along the
        minor axis; I = G + B. With plateaus I_a (first pixel) and I_b (last) averaged per
        side, the normalised values c = (I − I_a)/(I_b − I_a) sum to the length of the window
        beyond the edge, so the edge sits at v0 + h + ½ − Σc.
        """
        h = self.h
        v0 = np.rint(centre)
        # Window ends must be inside the image (the window is a straight segment).
        inside = (v0 >= h) & (v0 < self.limv_h) & self.u_ok
        if bool(inside.all()):
            base = v0.astype(np.intp) * self.sv + self.u_su
        else:
            base = (np.where(inside, v0, h).astype(np.intp) * self.sv
                    + np.where(inside, self.u_su, 0))
        ok = inside & self.slot
        pos = self.offsets + base  # (2h+1, n_sides, L), B channel
        # B + G in uint16 (exact): window sums and plateau values are integers.
        if len(self.flats) == 1:
            inten = np.add(self.flats[0].take(pos), self.flats1[0].take(pos), dtype=np.uint16)
        else:
            inten = np.empty(pos.shape, dtype=np.uint16)
            for flat, flat1, rows in zip(self.flats, self.flats1, self.image_rows, strict=True):
                p_img = pos[:, rows]
                np.add(flat.take(p_img), flat1.take(p_img), out=inten[:, rows],
                       dtype=np.uint16)
        # Rows: 1, I_a, I_b per sample; their per-side sums over the samples kept.
        ends = np.empty((3,) + v0.shape)
        ends[0] = 1.0
        ends[1] = inten[0]
        ends[2] = inten[-1]
        first, last = ends[1], ends[2]
        keep = ok
        for _ in range(2):  # plateau means; the second round without samples that disagree
            cnt, s_top, s_bot = np.einsum("ikj,kj->ik", ends, keep.astype(np.float64))
            cnt_safe = np.maximum(cnt, 1.0)
            top = (s_top / cnt_safe)[:, None]
            step = (s_bot / cnt_safe)[:, None] - top
            # A sample's own window ends must show the side's two plateaus: an occluder, a
            # shadow or clutter across the edge changes them (a quarter of the step is far
            # above noise).
            tol = 0.25 * np.abs(step)
            keep = (np.abs(first - top) < tol) & (np.abs(last - top - step) < tol) & ok
        good_side = (np.abs(step) >= min_contrast) & (cnt >= 3)[:, None]
        step_safe = np.where(good_side, step, 1.0)
        c_sum = (inten.sum(axis=0, dtype=np.float64) - (2 * h + 1) * top) / step_safe
        est = v0 + (h + 0.5) - c_sum
        valid = keep & good_side & (np.abs(est - centre) <= h - 0.5)
        return est, valid


def _fit_lines(X: Array, keep: Array) -> tuple[Array, Array, Array]:
    """Per-side (row) least-squares v = a + b·u over the kept samples; `X` (5, n_sides, L)
    holds 1, u, v, u², u·v per sample. Returns (a, b, count), each (n_sides,)."""
    S, Su, Sv, Suu, Suv = np.einsum("ikj,kj->ik", X, keep.astype(np.float64))
    det = S * Suu - Su * Su
    b = (S * Suv - Su * Sv) / np.where(np.abs(det) > 1e-12, det, 1.0)
    a = (Sv - b * Su) / np.where(S > 0, S, 1.0)
    return a, b, S


_ROBUST_ROUNDS = 2  # re-inclusion rounds after the middle-half fit


def _robust_lines(smp: _Samples, u: Array, v: Array, valid: Array) -> tuple[Array, Array, Array]:
    """Per-side line fits robust to occluders; returns (a, b, kept count).

    Occluders and clutter usually sit at a corner, where they bend a run of samples at one end
    of a side — too many, and with too much leverage, for a least-squares fit to shrug off. So
    the first fit uses only the middle half of each side (all of a side with fewer than 8
    samples); then every sample within 4 robust standard deviations (1.4826 × the median
    absolute residual, at least 0.05 px) of the line is taken back, twice.
    """
    pos = smp.pos_in_side
    short = smp.count < 8  # too few samples to spare half of them: start from all
    keep = valid & (((pos >= 0.25) & (pos < 0.75)) | short)
    X = np.empty((5,) + u.shape)
    X[0] = 1.0
    X[1] = u
    X[2] = v
    np.multiply(u, u, out=X[3])
    np.multiply(u, v, out=X[4])
    a, b, n = _fit_lines(X, keep)
    rows = np.arange(smp.n_sides)
    for _ in range(_ROBUST_ROUNDS):
        r = np.abs(v - (a[:, None] + b[:, None] * u))
        # Per-side median of the kept residuals: sort each row, samples not kept last.
        key = np.where(keep, np.minimum(r, 1e5), 5e5)
        key.sort(axis=1)
        median = key[rows, (np.maximum(n, 1.0) // 2).astype(np.intp)]
        thr = np.maximum(4.0 * 1.4826 * median, 0.05)
        keep = valid & (r <= thr[:, None])
        a, b, n = _fit_lines(X, keep)
    return a, b, n


def _corners_from_lines(lines: list[tuple[float, float, float]]) -> list[list[float]] | None:
    """Corner k of each quad is side k−1 ∩ side k (side k runs from corner k to k + 1);
    None if two neighbouring sides do not meet at a finite point."""
    out = []
    for q in (0, 4):
        for k in range(4):
            a1, b1, c1 = lines[q + (k - 1) % 4]
            a2, b2, c2 = lines[q + k]
            w = a1 * b2 - b1 * a2
            if not abs(w) >= 1e-12:
                return None
            x, y = (b1 * c2 - c1 * b2) / w, (c1 * a2 - a1 * c2) / w
            if not (math.isfinite(x) and math.isfinite(y)):
                return None
            out.append([x, y])
    return out


def _refine_group(jobs: list[_Job], layouts: list[list[tuple]], h: int, p: DetectionParams
                  ) -> list[Array | str]:
    """Sub-pixel corners (8, 2) of each job, or the reason refinement failed.

    Each side is sampled in windows centred on the chord between its coarse corners (good to
    ~1.5 px). The area estimate does not depend on where in the window the edge falls, so one
    pass is exact whenever every window holds the whole edge profile with clean plateaus at
    its ends; if some samples of an image failed or its edge sat near a window end, a second
    pass re-centres that image's windows on the first pass's estimate. Lines are fitted per
    side (in undistorted coordinates when a lens model is given) and intersected.
    """
    smp = _Samples(jobs, layouts, h)
    centre = smp.centre0
    est, valid = smp.measure(centre, p.min_contrast)
    frac = (valid.sum(axis=1) / smp.count[:, 0]).tolist()
    dev = np.where(valid, np.abs(est - centre), 0.0).max(axis=1).tolist()
    again = [min(frac[rows]) < 0.8 or max(dev[rows]) > h - 2.0 for rows in smp.image_rows]
    if any(again):
        move = valid
        if not all(again):
            move = valid & np.repeat(np.array(again), 8)[:, None]
        # Images that do not move their windows measure exactly what they measured before.
        centre = np.where(move, est, centre)
        est, valid = smp.measure(centre, p.min_contrast)

    u_s, v_s = smp.u, est
    lens = [job.K is not None and job.D is not None and bool(job.D.any()) for job in jobs]
    if any(lens):
        u_s, v_s = u_s.copy(), v_s.copy()
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-9)
        hz_all = np.array(smp.horizontal)[:, None]
        for job, rows, use in zip(jobs, smp.image_rows, lens, strict=True):
            if not use:
                continue
            hz_s = np.broadcast_to(hz_all[rows], u_s[rows].shape)
            uu, vv = u_s[rows], v_s[rows]
            xy = np.stack([np.where(hz_s, uu, vv), np.where(hz_s, vv, uu)], axis=-1)
            und = cv2.undistortPoints(xy.reshape(-1, 1, 2), job.K, job.D, P=job.K,
                                      criteria=crit).reshape(xy.shape)
            u_s[rows] = np.where(hz_s, und[..., 0], und[..., 1])
            v_s[rows] = np.where(hz_s, und[..., 1], und[..., 0])
    a, b, n_keep = _robust_lines(smp, u_s, v_s, valid)
    seen_all = (n_keep / smp.count[:, 0]).tolist()
    a_l, b_l, hz_l = a.tolist(), b.tolist(), smp.horizontal
    results: list[Array | str] = []
    for j, (job, rows) in enumerate(zip(jobs, smp.image_rows, strict=True)):
        seen = seen_all[rows]
        least = min(seen)
        if least < p.min_edge_fraction:
            k = seen.index(least)
            which = ("outer", "inner")[k // 4]
            results.append(f"{which} edge {k % 4} measured along only {100 * least:.0f} % of "
                           "its length (target partly occluded or low contrast)")
            continue
        # Lines from per-side fits: horizontal y = a + b·x → (b, −1, a); vertical
        # x = a + b·y → (−1, b, a).
        corners = _corners_from_lines([(bb, -1.0, aa) if hh else (-1.0, bb, aa) for aa, bb, hh
                                       in zip(a_l[rows], b_l[rows], hz_l[rows], strict=True)])
        if corners is None:
            results.append(_NO_CONVERGENCE)
            continue
        coarse = job.coarse.outer + job.coarse.inner
        if lens[j]:
            K, D = job.K, job.D
            out = np.array(corners)
            xn = np.column_stack([(out[:, 0] - K[0, 2]) / K[0, 0],
                                  (out[:, 1] - K[1, 2]) / K[1, 1], np.ones(8)])
            out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
            corners = out.reshape(8, 2).tolist()
        # The refined corners must be finite and within 4 px of the coarse ones.
        if not all(abs(x - cx) <= 4.0 and abs(y - cy) <= 4.0
                   for (x, y), (cx, cy) in zip(corners, coarse, strict=True)):
            results.append(_NO_CONVERGENCE)
            continue
        results.append(np.array(corners))
    return results


def _refine_all(jobs: list[_Job], p: DetectionParams) -> list[Array | str]:
    """Refine every job; jobs with the same window half-height share one set of array ops."""
    results: list[Array | str | None] = [None] * len(jobs)
    groups: dict[int, list[int]] = {}
    layouts: list[list[tuple] | None] = [None] * len(jobs)
    for j, job in enumerate(jobs):
        # The window must not reach the other rectangle's edge: the red band limits it.
        h = min(p.window_half + 1, math.floor(job.coarse.band - 2.0))
        layouts[j] = _side_layout(job) if h >= 2 else None
        if layouts[j] is None:
            results[j] = _TOO_SMALL
        else:
            groups.setdefault(h, []).append(j)
    for h, idx in groups.items():
        lays = [layouts[j] for j in idx]
        try:
            out = _refine_group([jobs[j] for j in idx], lays, h, p)  # type: ignore[arg-type]
        except cv2.error:
            if len(idx) == 1:
                raise
            # Find out which image OpenCV refused (reported per image below).
            out = []
            for j in idx:
                try:
                    out += _refine_group([jobs[j]], [layouts[j]], h, p)  # type: ignore[list-item]
                except cv2.error as exc:
                    out.append(_opencv_reason(exc))
        for j, r in zip(idx, out, strict=True):
            results[j] = r
    return results  # type: ignore[return-value]


# --------------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------------


def _opencv_reason(exc: cv2.error) -> str:
    return f"OpenCV error ({str(exc).strip().splitlines()[-1]})"


def detect_target_vertices(
    image_bgr: Array,
    camera_matrix: Array | None = None,
    dist_coeffs: Array | None = None,
    params: DetectionParams | None = None,
) -> DetectionResult:
    """The target's 8 vertices in a BGR image, in the contract order of protocol.target.

    `camera_matrix`/`dist_coeffs` (optional, OpenCV's) let straight target edges be fitted in
    undistorted coordinates; the vertices returned are raw (distorted) pixel coordinates
    either way. Never raises: odd input gives a "not found: …" reason.
    """
    return detect_target_vertices_many([image_bgr], [(camera_matrix, dist_coeffs)], params)[0]


def detect_target_vertices_many(
    images: list[Array],
    lenses: list[tuple[Array | None, Array | None]] | None = None,
    params: DetectionParams | None = None,
    stop_at_first_miss: bool = False,
    search_boxes: list[tuple[int, int, int, int] | None] | None = None,
) -> list[DetectionResult | None]:
    """`detect_target_vertices` of several images (e.g. a stereo pair) in one call.

    Same results as one call per image (the vertices to rounding, ~1e-12 px); the sub-pixel
    refinement of all images runs as one set of array operations, which is what makes the
    pair cheaper than two single images.
    `lenses`: per image (camera_matrix, dist_coeffs) or (None, None). With
    `stop_at_first_miss`, the images after the first one whose target is not found are not
    examined (their entries are None) — a stereo pair needs both. `search_boxes`: per image,
    where to look first (see `search_box`; a box only saves time, see _coarse_target).
    """
    p = params if params is not None else _DEFAULT_PARAMS
    n = len(images)
    lenses = lenses if lenses is not None else [(None, None)] * n
    boxes = search_boxes if search_boxes is not None else [None] * n
    results: list[DetectionResult | None] = [None] * n
    jobs: list[_Job] = []
    job_of: list[int] = []
    for i, (image, (K, D), box) in enumerate(zip(images, lenses, boxes, strict=True)):
        try:
            img = _check_image(image)
            coarse = img if isinstance(img, str) else _coarse_target(img, p, box)
        except cv2.error as exc:  # odd input OpenCV refuses: report, never raise
            coarse = _opencv_reason(exc)
        if isinstance(coarse, str):
            results[i] = _not_found(coarse)
            if stop_at_first_miss:
                break
            continue
        Km = None if K is None else np.asarray(K, dtype=np.float64)
        Dm = None if D is None else np.asarray(D, dtype=np.float64).ravel()
        jobs.append(_Job(img, coarse, Km, Dm))  # type: ignore[arg-type]
        job_of.append(i)
    if jobs:
        try:
            refined = _refine_all(jobs, p)
        except cv2.error as exc:
            refined = [_opencv_reason(exc)] * len(jobs)
        for i, r in zip(job_of, refined, strict=True):
            results[i] = (_not_found(r) if isinstance(r, str)
                          else DetectionResult(vertices_px=r, reason="ok"))
    return results


def track_target_vertices_many(
    images: list[Array],
    previous_px: list[Array],
    lenses: list[tuple[Array | None, Array | None]] | None = None,
    params: DetectionParams | None = None,
    border_px: float = 2.0,
) -> list[DetectionResult]:
    """The 8 vertices of each image refined from where they were in the previous frame.

    Tracking, the usual shortcut of a video-rate detector: at 18 FPS the target moves well
    under a pixel between frames in a hover, so the previous frame's vertices are better
    coarse corners than a fresh segmentation (steps 1–3), and step 4 alone — the same
    sub-pixel edge measurement and line fits, the same checks (edge contrast, plateaus, each
    side measured along ≥ half its length, corners within 4 px of where they started) —
    finds them again. Any doubt is a miss, never a guess: a side that no longer shows the
    target's edge, a corner that moved too far, or a vertex within `border_px` of the image
    edge (the target may be leaving the view) gives "not found: lost track", and the caller
    runs the full detection (`detect_target_vertices_many`), which says why.
    `previous_px`: per image, the (8, 2) vertices of the previous frame in contract order.
    """
    p = params if params is not None else _DEFAULT_PARAMS
    n = len(images)
    lenses = lenses if lenses is not None else [(None, None)] * n
    results: list[DetectionResult] = [_not_found("lost track")] * n
    jobs: list[_Job] = []
    job_of: list[int] = []
    for i, (image, prev, (K, D)) in enumerate(zip(images, previous_px, lenses, strict=True)):
        img = _check_image(image)
        if isinstance(img, str):
            results[i] = _not_found(img)
            continue
        q = np.asarray(prev, dtype=np.float64).reshape(8, 2).tolist()
        outer, inner = q[:4], q[4:]
        band = _band_inside(inner, outer)
        if band is None:
            continue
        jobs.append(_Job(img, _Coarse(outer=outer, inner=inner, band=band),
                         None if K is None else np.asarray(K, dtype=np.float64),
                         None if D is None else np.asarray(D, dtype=np.float64).ravel()))
        job_of.append(i)
    if not jobs:
        return results
    try:
        refined = _refine_all(jobs, p)
    except cv2.error:
        return results
    for i, job, r in zip(job_of, jobs, refined, strict=True):
        if isinstance(r, str):
            continue
        H, W = job.img.shape[:2]
        xs, ys = r[:4, 0], r[:4, 1]
        if (xs.min() < border_px or ys.min() < border_px or xs.max() > W - 1 - border_px
                or ys.max() > H - 1 - border_px):
            continue
        results[i] = DetectionResult(vertices_px=r, reason="ok")
    return results


def _check_image(image: object) -> Array | str:
    """A C-contiguous uint8 H×W×3 array, or why the input cannot be one."""
    if not isinstance(image, np.ndarray):
        return f"not an image array ({type(image).__name__})"
    if image.ndim != 3 or image.shape[2] != 3:
        return f"not a 3-channel BGR colour image (shape {image.shape})"
    if image.dtype != np.uint8:
        return f"unsupported pixel type {image.dtype} (8-bit BGR expected)"
    if image.shape[0] < 16 or image.shape[1] < 16:
        return f"image too small ({image.shape[1]}×{image.shape[0]})"
    return np.ascontiguousarray(image)
