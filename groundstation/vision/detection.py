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
    """4 corners (4, 2) of a contour that is a convex quadrilateral, else None."""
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
    return approx.reshape(4, 2).astype(np.float64)


def _fit_quad_sides(points: Array, quad: Array, towards_centre: bool) -> Array | None:
    """Corners of `quad` (4, 2) re-estimated from lines fitted to the contour `points`.

    approxPolyDP's vertices are contour points, which cut corners by a pixel or more; a
    total-least-squares line through the middle 60 % of each side's run of contour points
    (moments from cumulative sums: one pass for all four sides), moved half a
    pixel off the red region (contour points are the centres of the red boundary pixels, the
    edge runs along their outer side), and intersected with its neighbours, gives the corners
    to about half a mask pixel. `towards_centre`: the red region lies outside this quad (the
    hole), so "off the red" is towards the centre.
    """
    n_pts = points.shape[0]
    idx = np.abs(points[:, None, :] - quad[None, :, :]).sum(axis=2).argmin(axis=0).tolist()
    # Moments of any run of contour points from cumulative sums over the contour twice over.
    P2 = np.concatenate([points, points]).astype(np.float64)
    x, y = P2[:, 0], P2[:, 1]
    cum = np.zeros((6, 2 * n_pts + 1))
    np.cumsum(np.stack([np.ones_like(x), x, y, x * x, y * y, x * y]), axis=1, out=cum[:, 1:])
    runs = []
    for k in range(4):
        a, b = idx[k], idx[(k + 1) % 4]
        n = (b - a) % n_pts
        if n > n_pts // 2:  # the contour runs the other way round
            a, n = b, (a - b) % n_pts
        lo, hi = a + int(0.2 * n), a + int(math.ceil(0.8 * n))
        if hi - lo < 3:
            return None
        runs.append((lo, hi))
    lo_i = [r[0] for r in runs]
    hi_i = [r[1] for r in runs]
    mom = (cum[:, hi_i] - cum[:, lo_i]).T.tolist()  # per side: n, Σx, Σy, Σx², Σy², Σxy
    cx, cy = (float(v) for v in quad.mean(axis=0))
    sign_away = 1.0 if towards_centre else -1.0
    lines = []
    for n, sx, sy, sxx, syy, sxy in mom:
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
        out.append(((b1 * c2 - c1 * b2) / w, (c1 * a2 - a1 * c2) / w))
    arr = np.array(out)
    if not np.all(np.isfinite(arr)) or float(np.abs(arr - quad).max()) > 3.0:
        return None
    return arr


@dataclass(frozen=True)
class _Coarse:
    outer: Array  # (4, 2) full-resolution pixel coordinates, image order TL, TR, BR, BL
    inner: Array


def _coarse_quads(
    mask: Array, scale: int, offset: tuple[int, int], full_size: tuple[int, int],
    p: DetectionParams,
) -> _Coarse | str:
    """The target's two quadrilaterals from a red mask, or the reason they are not there.

    `mask` pixel (i, j) at `scale` covers full-resolution pixels whose centre is at
    scale·(i, j) + (scale − 1)/2 + offset.
    """
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None or len(contours) == 0:
        return "no red region"
    hier = hierarchy[0]
    s2 = float(scale * scale)
    best, best_area = -1, 0.0
    for i, c in enumerate(contours):
        if hier[i][3] != -1:
            continue
        a = abs(cv2.contourArea(c)) * s2
        if a > best_area:
            best, best_area = i, a
    if best < 0 or best_area < p.min_area_px:
        return "no red region large enough"
    outer_c = contours[best]
    x, y, w, h = cv2.boundingRect(outer_c)
    mh, mw = mask.shape[:2]
    W, H = full_size
    ox, oy = offset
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
    f_out = _fit_quad_sides(outer_c.reshape(-1, 2).astype(np.float64), q_out, False)
    f_in = _fit_quad_sides(contours[hole].reshape(-1, 2).astype(np.float64), q_in, True)
    q_out = q_out if f_out is None else f_out
    q_in = q_in if f_in is None else f_in
    shift = np.array([ox + (scale - 1) / 2.0, oy + (scale - 1) / 2.0])
    q_out = _order_tl_tr_br_bl(q_out * scale + shift)
    q_in = _match_cyclic_order(q_out, _order_tl_tr_br_bl(q_in * scale + shift))
    if not _inside(q_in, q_out):
        return "inner rectangle is not inside the red one"
    return _Coarse(outer=q_out, inner=q_in)


def _order_tl_tr_br_bl(q: Array) -> Array:
    """Corners clockwise on screen (y down), starting from the one nearest the top-left."""
    pts = q.tolist()
    cx = sum(p[0] for p in pts) / 4.0
    cy = sum(p[1] for p in pts) / 4.0
    pts.sort(key=lambda p: math.atan2(p[1] - cy, p[0] - cx))
    start = min(range(4), key=lambda i: pts[i][0] + pts[i][1])
    return np.array(pts[start:] + pts[:start])


def _match_cyclic_order(outer: Array, inner: Array) -> Array:
    """The cyclic rotation of `inner` (already clockwise) whose corners best match `outer`'s
    directions from the centre — keeps outer and inner consistent under roll."""
    def unit_dirs(q: list[list[float]]) -> list[tuple[float, float]]:
        cx = sum(p[0] for p in q) / 4.0
        cy = sum(p[1] for p in q) / 4.0
        out = []
        for x, y in q:
            n = math.hypot(x - cx, y - cy) or 1e-12
            out.append(((x - cx) / n, (y - cy) / n))
        return out

    o, i = unit_dirs(outer.tolist()), unit_dirs(inner.tolist())
    best = max(range(4), key=lambda k: sum(o[j][0] * i[(j + k) % 4][0]
                                           + o[j][1] * i[(j + k) % 4][1] for j in range(4)))
    return np.roll(inner, -best, axis=0)


def _inside(inner: Array, outer: Array) -> bool:
    """True if every corner of `inner` lies strictly inside the convex quadrilateral `outer`."""
    o = outer.tolist()
    signs = set()
    for x, y in inner.tolist():
        for k in range(4):
            (ax, ay), (bx, by) = o[k], o[(k + 1) % 4]
            cr = (bx - ax) * (y - ay) - (by - ay) * (x - ax)
            signs.add(None if cr == 0 else cr > 0)
    return signs in ({True}, {False})


# --------------------------------------------------------------------------------------------
# Sub-pixel refinement
# --------------------------------------------------------------------------------------------


def _edge_samples(
    flat: Array, width: int, height: int, sides: _Sides, centre: Array, h: int,
    min_contrast: float,
) -> tuple[Array, Array]:
    """One sub-pixel edge estimate per sample (area method), and a validity mask.

    For sample k on side s, pixels at (u_k, round(centre_k) + w), w = −h … h, along the
    minor axis; I = G + B. With plateaus I_a (first pixel) and I_b (last) averaged per side,
    the normalised values c = (I − I_a)/(I_b − I_a) sum to the length of the window beyond the
    edge, so the edge sits at v0 + h + ½ − Σc. Samples are grouped by side (contiguous).
    """
    s = sides.sample_side
    u = sides.sample_u
    v0 = np.rint(centre)
    hz = sides.horizontal[s]
    # Window ends must be inside the image (the window is a straight segment).
    lo_v, hi_v = v0 - h, v0 + h
    limit_v = np.where(hz, height, width)
    limit_u = np.where(hz, width, height)
    ok = (lo_v >= 0) & (hi_v < limit_v) & (u >= 0) & (u < limit_u)
    v0c = np.where(ok, v0, h)
    uc = np.where(ok, u, 0)
    # Flat index of (u, v) = (y·width + x)·3: x = u, y = v for horizontal sides.
    base = np.where(hz, v0c * width + uc, uc * width + v0c) * 3.0
    stride = np.where(hz, width * 3.0, 3.0)  # one step along the minor axis
    w = np.arange(-h, h + 1, dtype=np.float64)[:, None]
    pos = (base + w * stride).astype(np.intp)  # (2h+1, N), B channel
    inten = flat.take(pos).astype(np.float64) + flat.take(pos + 1)  # B + G
    starts = sides.starts
    first, last = inten[0], inten[-1]
    w = ok.astype(np.float64)
    for _ in range(2):  # plateau means; the second round without samples that disagree
        cnt, s_top, s_bot = np.add.reduceat(np.vstack([w, first * w, last * w]), starts, axis=1)
        cnt_safe = np.maximum(cnt, 1.0)
        top = s_top / cnt_safe
        step = s_bot / cnt_safe - top
        # A sample's own window ends must show the side's two plateaus: an occluder, a shadow
        # or clutter across the edge changes them (a quarter of the step is far above noise).
        tol = 0.25 * np.abs(step)[s]
        plateaus = ok & (np.abs(first - top[s]) < tol) & (np.abs(last - top[s] - step[s]) < tol)
        w = plateaus.astype(np.float64)
    good_side = (np.abs(step) >= min_contrast) & (cnt >= 3)
    step_safe = np.where(good_side, step, 1.0)
    c_sum = (inten.sum(axis=0) - (2 * h + 1) * top[s]) / step_safe[s]
    est = v0 + (h + 0.5) - c_sum
    valid = plateaus & good_side[s] & (np.abs(est - centre) <= h - 0.5)
    return est, valid


@dataclass
class _Sides:
    """The 8 sides (4 outer, 4 inner) and their sample positions along the major axis."""

    horizontal: Array  # (8,) bool: |dx| ≥ |dy|, sample columns; else sample rows
    sample_side: Array  # (N,) side of each sample
    sample_u: Array  # (N,) major-axis coordinate of each sample (integer-valued float)
    chord_a: Array  # (8,) chord through the coarse corners: v = a + b·u
    chord_b: Array
    starts: Array  # (8,) index of each side's first sample (every side has samples)

    @property
    def count(self) -> int:
        return int(self.horizontal.size)


def _make_sides(corners: Array, margin_frac: float = 0.12, margin_min: float = 3.0) -> _Sides:
    """Sample positions for the 8 sides of the two quads in `corners` (8, 2).

    Per-side scalars are computed in plain Python: on 8 values numpy's call overhead, not
    arithmetic, is the cost.
    """
    c = corners.tolist()
    hz, ca, cb, first, counts = [], [], [], [], []
    for k in range(8):
        ax, ay = c[k]
        bx, by = c[(k + 1) % 4 + (k // 4) * 4]
        h = abs(bx - ax) >= abs(by - ay)
        ua, ub, va, vb = (ax, bx, ay, by) if h else (ay, by, ax, bx)
        du = ub - ua
        slope = (vb - va) / du if abs(du) > 1e-9 else 0.0
        lo, hi = min(ua, ub), max(ua, ub)
        m = max(margin_frac * (hi - lo), margin_min)
        f, last = math.ceil(lo + m), math.floor(hi - m)
        hz.append(h)
        ca.append(va - slope * ua)
        cb.append(slope)
        first.append(f)
        counts.append(max(last - f + 1, 0))
    cnt = np.array(counts, dtype=np.intp)
    starts = np.cumsum(cnt) - cnt
    side = np.repeat(np.arange(8), cnt)
    u = np.arange(int(cnt.sum()), dtype=np.float64) + np.repeat(
        np.array(first, dtype=np.float64) - starts, cnt)
    return _Sides(horizontal=np.array(hz), sample_side=side, sample_u=u, chord_a=np.array(ca),
                  chord_b=np.array(cb), starts=starts)


def _fit_lines(u: Array, v: Array, starts: Array, keep: Array) -> tuple[Array, Array, Array]:
    """Per-side least-squares v = a + b·u over the kept samples (sides contiguous, starting
    at `starts`); returns (a, b, count)."""
    w = keep.astype(np.float64)
    wu = w * u
    S, Su, Sv, Suu, Suv = np.add.reduceat(np.vstack([w, wu, w * v, wu * u, wu * v]), starts,
                                          axis=1)
    det = S * Suu - Su * Su
    b = (S * Suv - Su * Sv) / np.where(np.abs(det) > 1e-12, det, 1.0)
    a = (Sv - b * Su) / np.where(S > 0, S, 1.0)
    return a, b, S


def _homogeneous(a: Array, b: Array, hz: Array) -> list[tuple[float, float, float]]:
    """Lines from per-side fits: horizontal y = a + b·x → (b, −1, a); vertical x = a + b·y →
    (−1, b, a)."""
    return [(bb, -1.0, aa) if h else (-1.0, bb, aa)
            for aa, bb, h in zip(a.tolist(), b.tolist(), hz.tolist(), strict=True)]


def _corners_from_lines(lines: list[tuple[float, float, float]]) -> Array | None:
    """Corner k of each quad is side k−1 ∩ side k (side k runs from corner k to k + 1)."""
    out = []
    for q in (0, 4):
        for k in range(4):
            a1, b1, c1 = lines[q + (k - 1) % 4]
            a2, b2, c2 = lines[q + k]
            w = a1 * b2 - b1 * a2
            if abs(w) < 1e-12:
                return None
            out.append(((b1 * c2 - c1 * b2) / w, (c1 * a2 - a1 * c2) / w))
    arr = np.array(out)
    return arr if np.all(np.isfinite(arr)) else None


_ROBUST_ROUNDS = 2  # re-inclusion rounds after the middle-half fit


def _robust_lines(sides: _Sides, u: Array, v: Array, valid: Array) -> tuple[Array, Array, Array]:
    """Per-side line fits robust to occluders; returns (a, b, kept count).

    Occluders and clutter usually sit at a corner, where they bend a run of samples at one end
    of a side — too many, and with too much leverage, for a least-squares fit to shrug off. So
    the first fit uses only the middle half of each side (all of a side with fewer than 8
    samples); then every sample within 4 robust standard deviations (1.4826 × the median
    absolute residual, at least 0.05 px) of the line is taken back, twice.
    """
    s = sides.sample_side
    counts = np.bincount(s, minlength=8).astype(np.float64)
    pos = (np.arange(s.size) - sides.starts[s]) / counts[s]
    short = counts[s] < 8  # too few samples to spare half of them: start from all
    keep = valid & ((pos >= 0.25) & (pos < 0.75) | short)
    a, b, n = _fit_lines(u, v, sides.starts, keep)
    group = s * 1e6  # per-side medians with one sort: samples are grouped by side
    for _ in range(_ROBUST_ROUNDS):
        r = np.abs(v - (a[s] + b[s] * u))
        key = np.sort(np.where(keep, np.minimum(r, 1e5), 5e5) + group)
        mid = sides.starts + (np.maximum(n, 1.0) // 2).astype(np.intp)
        median = key[np.minimum(mid, s.size - 1)] - group[sides.starts]
        thr = np.maximum(4.0 * 1.4826 * median, 0.05)
        keep = valid & (r <= thr[s])
        a, b, n = _fit_lines(u, v, sides.starts, keep)
    return a, b, n


def _refine(
    img: Array, coarse: _Coarse, p: DetectionParams, K: Array | None, D: Array | None
) -> Array | str:
    """Sub-pixel corners (8, 2) from the coarse quads, or the reason refinement failed.

    Each side is sampled in windows centred on the chord between its coarse corners (good to
    ~1.5 px). The area estimate does not depend on where in the window the edge falls, so one
    pass is exact whenever every window holds the whole edge profile with clean plateaus at
    its ends; if some samples failed or the edge sat near a window end, a second pass re-centres
    each window on the first pass's estimate. Lines are fitted per side (in undistorted
    coordinates when a lens model is given) and intersected.
    """
    H, W = img.shape[:2]
    flat = img.reshape(-1)
    corners0 = np.vstack([coarse.outer, coarse.inner])
    too_small = "target too small in the image to refine its corners"
    # The window must not reach the other rectangle's edge: the red band limits it.
    h = int(min(p.window_half + 1, np.floor(_band_width(coarse.outer, coarse.inner) - 2.0)))
    if h < 2:
        return too_small
    # Keep windows off the neighbouring edge's (blurred) profile near each corner: 5 px covers
    # the coarse corners' error (≤ ~2.5 px) plus a blurred ramp; less on a small target, whose
    # coarse corners come from a full-resolution mask (≤ ~1 px).
    shortest = min(float(np.hypot(*(corners0[k] - corners0[(k + 1) % 4 + (k // 4) * 4])))
                   for k in range(8))
    sides = _make_sides(corners0, margin_min=min(5.0, max(2.0, 0.25 * shortest)))
    counts = np.bincount(sides.sample_side, minlength=8)
    if np.any(counts < 3):
        return too_small  # (also guarantees every side has samples, as reduceat needs)
    s = sides.sample_side
    centre = sides.chord_a[s] + sides.chord_b[s] * sides.sample_u
    est, valid = _edge_samples(flat, W, H, sides, centre, h, p.min_contrast)
    frac = np.add.reduceat(valid.astype(np.float64), sides.starts) / counts
    near_end = np.abs(np.where(valid, est - centre, 0.0)).max() > h - 2.0
    if float(frac.min()) < 0.8 or near_end:
        centre = np.where(valid, est, centre)
        est, valid = _edge_samples(flat, W, H, sides, centre, h, p.min_contrast)

    u_s, v_s = sides.sample_u, est
    use_lens = K is not None and D is not None and bool(np.any(D != 0))
    if use_lens:
        hz_s = sides.horizontal[s]
        xy = np.column_stack([np.where(hz_s, u_s, v_s), np.where(hz_s, v_s, u_s)])
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-9)
        und = cv2.undistortPoints(xy.reshape(-1, 1, 2), K, D, P=K, criteria=crit).reshape(-1, 2)
        u_s = np.where(hz_s, und[:, 0], und[:, 1])
        v_s = np.where(hz_s, und[:, 1], und[:, 0])
    a, b, n_keep = _robust_lines(sides, u_s, v_s, valid)
    seen = n_keep / counts
    if float(seen.min()) < p.min_edge_fraction:
        k = int(np.argmin(seen))
        which = ("outer", "inner")[k // 4]
        return (f"{which} edge {k % 4} measured along only {100 * seen[k]:.0f} % of its "
                "length (target partly occluded or low contrast)")
    out = _corners_from_lines(_homogeneous(a, b, sides.horizontal))
    if out is None:
        return "corner refinement did not converge"
    if use_lens:
        xn = np.column_stack([(out[:, 0] - K[0, 2]) / K[0, 0], (out[:, 1] - K[1, 2]) / K[1, 1],
                              np.ones(8)])
        out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
        out = out.reshape(8, 2)
    if not np.all(np.isfinite(out)) or float(np.abs(out - corners0).max()) > 4.0:
        return "corner refinement did not converge"
    return out


def _band_width(outer: Array, inner: Array) -> float:
    """Smallest distance from an inner corner to an outer side's line (the red band)."""
    o, ins = outer.tolist(), inner.tolist()
    best = math.inf
    for k in range(4):
        (ax, ay), (bx, by) = o[k], o[(k + 1) % 4]
        dx, dy = bx - ax, by - ay
        n = math.hypot(dx, dy) or 1e-9
        for x, y in ins:
            best = min(best, abs((x - ax) * dy - (y - ay) * dx) / n)
    return best


# --------------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------------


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
    p = params if params is not None else DetectionParams()
    try:
        img = _check_image(image_bgr)
        if isinstance(img, str):
            return _not_found(img)
        H, W = img.shape[:2]
        K = None if camera_matrix is None else np.asarray(camera_matrix, dtype=np.float64)
        D = None if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64).ravel()
        coarse: _Coarse | str
        if W >= 64 and H >= 64:
            small = cv2.resize(img, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
            coarse = _coarse_quads(_red_mask(small, p), 2, (0, 0), (W, H), p)
            if isinstance(coarse, _Coarse) and _band_width(coarse.outer, coarse.inner) < 12.0:
                coarse = _full_res_roi(img, coarse, p)
        else:
            coarse = _coarse_quads(_red_mask(img, p), 1, (0, 0), (W, H), p)
        if isinstance(coarse, str):
            return _not_found(coarse)
        refined = _refine(img, coarse, p, K, D)
        if isinstance(refined, str):
            return _not_found(refined)
        return DetectionResult(vertices_px=refined, reason="ok")
    except cv2.error as exc:  # odd input OpenCV refuses: report, never raise
        return _not_found(f"OpenCV error ({str(exc).strip().splitlines()[-1]})")


def _full_res_roi(img: Array, coarse: _Coarse, p: DetectionParams) -> _Coarse | str:
    """Coarse quads again, at full resolution in a box around a small target."""
    H, W = img.shape[:2]
    x0 = max(int(np.floor(coarse.outer[:, 0].min())) - 8, 0)
    y0 = max(int(np.floor(coarse.outer[:, 1].min())) - 8, 0)
    x1 = min(int(np.ceil(coarse.outer[:, 0].max())) + 9, W)
    y1 = min(int(np.ceil(coarse.outer[:, 1].max())) + 9, H)
    roi = np.ascontiguousarray(img[y0:y1, x0:x1])
    return _coarse_quads(_red_mask(roi, p), 1, (x0, y0), (W, H), p)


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
