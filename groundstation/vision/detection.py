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
   check (a partly occluded rectangle is not a quadrilateral of the contour's area).
4. **Sub-pixel refinement** of every side. The renderer — and a real sensor — integrates the
   scene over each pixel's area, so along any image column the sum of the normalised
   intensities across a straight edge equals the length of the column lying on one side of
   it: that sum *is* the sub-pixel edge position, with no model of the blur profile and no
   bias from where the pixel grid falls (unlike a 50 % crossing or cornerSubPix). Each side
   gets one such estimate per column (row, for steep sides) in a window centred on the edge,
   plateau levels measured at the window ends; two passes (the second centred on the first's
   result), a least-squares line per side with outlier rejection, and adjacent lines
   intersected give the corners. With a lens model the edge samples are undistorted before
   the line fit and the corners distorted back, so the output is always raw pixel
   coordinates.
5. **Order**: per rectangle TL, TR, BR, BL in the image (clockwise on screen from the corner
   nearest the top-left), outer first; the inner rectangle's cyclic order is the rotation
   that best matches the outer one. For an upright view this is the contract order of
   protocol.target (the board faces the cameras, image x = target X, image y = −target Y).

Never raises on odd input (grey, black, all red, tiny, wrong dtype): returns "not found: …".
"""

from __future__ import annotations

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
    """

    min_saturation: int = 80
    min_value: int = 40
    hue_half_width: int = 14
    min_area_px: float = 60.0
    min_hole_fraction: float = 0.04
    area_tolerance: float = 0.12
    window_half: int = 4
    min_contrast: float = 60.0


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
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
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
    shift = np.array([ox + (scale - 1) / 2.0, oy + (scale - 1) / 2.0])
    q_out = _order_tl_tr_br_bl(q_out * scale + shift)
    q_in = _match_cyclic_order(q_out, _order_tl_tr_br_bl(q_in * scale + shift))
    if not _inside(q_in, q_out):
        return "inner rectangle is not inside the red one"
    return _Coarse(outer=q_out, inner=q_in)


def _order_tl_tr_br_bl(q: Array) -> Array:
    """Corners clockwise on screen (y down), starting from the one nearest the top-left."""
    c = q.mean(axis=0)
    ang = np.arctan2(q[:, 1] - c[1], q[:, 0] - c[0])
    q = q[np.argsort(ang)]
    start = int(np.argmin(q[:, 0] + q[:, 1]))
    return np.roll(q, -start, axis=0)


_ROLLS = np.array([[(i + k) % 4 for i in range(4)] for k in range(4)])


def _match_cyclic_order(outer: Array, inner: Array) -> Array:
    """The cyclic rotation of `inner` (already clockwise) whose corners best match `outer`'s
    directions from the centre — keeps outer and inner consistent under roll."""
    d_o = outer - outer.mean(axis=0)
    d_i = inner - inner.mean(axis=0)
    d_o = d_o / np.hypot(d_o[:, 0], d_o[:, 1])[:, None]
    d_i = d_i / np.hypot(d_i[:, 0], d_i[:, 1])[:, None]
    score = (d_i[_ROLLS] * d_o[None]).sum(axis=(1, 2))  # (4,) one per rotation
    return inner[_ROLLS[int(np.argmax(score))]]


def _inside(inner: Array, outer: Array) -> bool:
    """True if every corner of `inner` lies strictly inside the convex quadrilateral `outer`."""
    d = np.roll(outer, -1, axis=0) - outer
    rel = inner[:, None, :] - outer[None, :, :]  # (4 inner, 4 sides, 2)
    cross = d[None, :, 0] * rel[:, :, 1] - d[None, :, 1] * rel[:, :, 0]
    return bool(np.all(cross > 0) or np.all(cross < 0))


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
    okf = ok.astype(np.float64)
    sums = np.add.reduceat(np.vstack([okf, inten[0] * okf, inten[-1] * okf]), starts, axis=1)
    cnt = sums[0]
    cnt_safe = np.maximum(cnt, 1.0)
    top = sums[1] / cnt_safe
    step = sums[2] / cnt_safe - top
    good_side = (np.abs(step) >= min_contrast) & (cnt >= 3)
    step_safe = np.where(good_side, step, 1.0)
    c_sum = (inten.sum(axis=0) - (2 * h + 1) * top[s]) / step_safe[s]
    est = v0 + (h + 0.5) - c_sum
    valid = ok & good_side[s] & (np.abs(est - centre) <= h - 0.5)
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
    """Sample positions for the 8 sides of the two quads in `corners` (8, 2)."""
    idx_a = np.array([0, 1, 2, 3, 4, 5, 6, 7])
    idx_b = np.array([1, 2, 3, 0, 5, 6, 7, 4])
    A, B = corners[idx_a], corners[idx_b]
    D = B - A
    hz = np.abs(D[:, 0]) >= np.abs(D[:, 1])
    ua = np.where(hz, A[:, 0], A[:, 1])
    ub = np.where(hz, B[:, 0], B[:, 1])
    va = np.where(hz, A[:, 1], A[:, 0])
    vb = np.where(hz, B[:, 1], B[:, 0])
    du = ub - ua
    slope = (vb - va) / np.where(np.abs(du) > 1e-9, du, 1.0)
    lo = np.minimum(ua, ub)
    hi = np.maximum(ua, ub)
    span = hi - lo
    m = np.maximum(margin_frac * span, margin_min)
    first = np.ceil(lo + m)
    last = np.floor(hi - m)
    counts = np.maximum(last - first + 1.0, 0.0).astype(np.intp)
    side = np.repeat(np.arange(8), counts)
    u = np.arange(int(counts.sum()), dtype=np.float64) + np.repeat(
        first - (np.cumsum(counts) - counts), counts)
    return _Sides(horizontal=hz, sample_side=side, sample_u=u, chord_a=va - slope * ua,
                  chord_b=slope, starts=np.cumsum(counts) - counts)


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


def _homogeneous(a: Array, b: Array, hz: Array) -> Array:
    """Lines (8, 3) from per-side fits: horizontal y = a + b·x → (b, −1, a); vertical
    x = a + b·y → (−1, b, a)."""
    one = np.ones_like(a)
    return np.where(hz[:, None], np.column_stack([b, -one, a]), np.column_stack([-one, b, a]))


def _line_minor(lines: Array, side: Array, hz: Array, u: Array) -> Array:
    """Minor-axis coordinate of each sample on its side's line (u: major-axis coordinate)."""
    L = lines[side]
    h = hz[side]
    den = np.where(h, L[:, 1], L[:, 0])
    num = np.where(h, L[:, 0], L[:, 1]) * u + L[:, 2]
    return -num / np.where(np.abs(den) > 1e-12, den, 1e-12)


_PREV_SIDE = np.array([3, 0, 1, 2, 7, 4, 5, 6])


def _corners_from_lines(lines: Array) -> Array | None:
    """Corner k of each quad is side k−1 ∩ side k (side k runs from corner k to k + 1)."""
    L1 = lines[_PREV_SIDE]
    L2 = lines
    x = L1[:, 1] * L2[:, 2] - L1[:, 2] * L2[:, 1]
    y = L1[:, 2] * L2[:, 0] - L1[:, 0] * L2[:, 2]
    w = L1[:, 0] * L2[:, 1] - L1[:, 1] * L2[:, 0]
    if float(np.abs(w).min()) < 1e-12:
        return None
    out = np.column_stack([x / w, y / w])
    return out if np.all(np.isfinite(out)) else None


def _robust_lines(sides: _Sides, u: Array, v: Array, valid: Array) -> tuple[Array, Array, Array]:
    """Per-side line fits, one round of outlier rejection (3σ, at least 0.25 px) and a refit;
    returns (a, b, kept count)."""
    s = sides.sample_side
    a, b, n = _fit_lines(u, v, sides.starts, valid)
    r = v - (a[s] + b[s] * u)
    rr = np.where(valid, r * r, 0.0)
    rms = np.sqrt(np.add.reduceat(rr, sides.starts) / np.maximum(n, 1.0))
    keep = valid & (np.abs(r) <= np.maximum(3.0 * rms[s], 0.25))
    return _fit_lines(u, v, sides.starts, keep)


def _refine(
    img: Array, coarse: _Coarse, p: DetectionParams, K: Array | None, D: Array | None
) -> Array | str:
    """Sub-pixel corners (8, 2) from the coarse quads, or the reason refinement failed.

    Pass A samples each side in a window centred on the chord between the coarse corners and
    fits lines (corners good to ~0.1 px); pass B resamples the full sides between those
    corners, centred on the pass-A lines, and gives the final fit (in undistorted coordinates
    when a lens model is given).
    """
    H, W = img.shape[:2]
    flat = img.reshape(-1)
    corners0 = np.vstack([coarse.outer, coarse.inner])
    # The window must not reach the other rectangle's edge: the red band limits it.
    band = _band_width(coarse.outer, coarse.inner)
    h_a = int(min(p.window_half + 1, np.floor(band - 2.0)))
    if h_a < 2:
        return "target too small in the image to refine its corners"
    too_small = "target too small in the image to refine its corners"

    sides = _make_sides(corners0)
    if np.any(np.bincount(sides.sample_side, minlength=8) < 3):
        return too_small  # (also guarantees every side has samples, as reduceat needs)
    s = sides.sample_side
    centre = sides.chord_a[s] + sides.chord_b[s] * sides.sample_u
    est, valid = _edge_samples(flat, W, H, sides, centre, h_a, p.min_contrast)
    a, b, n_keep = _robust_lines(sides, sides.sample_u, est, valid)
    if np.any(n_keep < 3):
        return "an edge of the target could not be measured (occluded or low contrast)"
    lines = _homogeneous(a, b, sides.horizontal)
    corners_a = _corners_from_lines(lines)
    size = float(np.ptp(corners0[:4], axis=0).max())
    if corners_a is None or float(np.abs(corners_a - corners0).max()) > max(6.0, 0.2 * size):
        return "corner refinement did not converge"

    sides_b = _make_sides(corners_a)
    if np.any(np.bincount(sides_b.sample_side, minlength=8) < 3):
        return too_small
    s = sides_b.sample_side
    centre = _line_minor(lines, s, sides_b.horizontal, sides_b.sample_u)
    h_b = max(2, min(p.window_half, h_a))
    est, valid = _edge_samples(flat, W, H, sides_b, centre, h_b, p.min_contrast)
    u_s, v_s = sides_b.sample_u, est
    use_lens = K is not None and D is not None and bool(np.any(D != 0))
    if use_lens:
        hz_s = sides_b.horizontal[s]
        xy = np.column_stack([np.where(hz_s, u_s, v_s), np.where(hz_s, v_s, u_s)])
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-9)
        und = cv2.undistortPoints(xy.reshape(-1, 1, 2), K, D, P=K, criteria=crit).reshape(-1, 2)
        u_s = np.where(hz_s, und[:, 0], und[:, 1])
        v_s = np.where(hz_s, und[:, 1], und[:, 0])
    a, b, n_keep = _robust_lines(sides_b, u_s, v_s, valid)
    if np.any(n_keep < 3):
        return "an edge of the target could not be measured (occluded or low contrast)"
    out = _corners_from_lines(_homogeneous(a, b, sides_b.horizontal))
    if out is None:
        return "corner refinement did not converge"
    if use_lens:
        xn = np.column_stack([(out[:, 0] - K[0, 2]) / K[0, 0], (out[:, 1] - K[1, 2]) / K[1, 1],
                              np.ones(8)])
        out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
        out = out.reshape(8, 2)
    if not np.all(np.isfinite(out)) or float(np.abs(out - corners_a).max()) > 2.0:
        return "corner refinement did not converge"
    return out


def _band_width(outer: Array, inner: Array) -> float:
    """Smallest distance from an inner corner to an outer side's line (the red band)."""
    d = np.roll(outer, -1, axis=0) - outer
    n = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(d[:, 0], d[:, 1]),
                                                          1e-9)[:, None]
    dist = (inner[:, None, :] - outer[None, :, :]) * n[None, :, :]
    return float(np.abs(dist.sum(axis=2)).min())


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
