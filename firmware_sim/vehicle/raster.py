"""A sub-pixel-exact rasteriser for convex polygons: what each pixel's area integrates.

Rendering model — why not cv2.fillPoly(LINE_AA)? OpenCV's anti-aliased polygon fill grows the
polygon by about half a pixel per side and its edge ramp is not linear in the sub-pixel offset
(measured on OpenCV 5.1: an edge moved by ¼ px changes the boundary pixel by 53 → 18 → 0/173 →
109 grey levels). The detector is benchmarked at ≪ 0.1 px, so the renderer must be better than that.
Here every pixel gets the exact *area* of its 1×1 footprint covered by a straight edge (a box
filter, what an ideal sensor pixel integrates): for a half-plane with unit normal n the covered
fraction is the CDF of |n_x|·U₁ + |n_y|·U₂, U ~ U(−½, ½), a trapezoid whose CDF has a closed
form (`_halfplane_coverage`). A convex polygon's coverage is the product of its edges'
coverages — exact along every edge, a close approximation only in the pixel or two at each
corner.

Cost ∝ what the cameras see, not the frame: the uniform background is a copy of a cached
template, cv2.fillConvexPoly paints each interior, and only the pixels an edge can touch (a
3-pixel band along it) are recomputed analytically and overwritten. For nested layers
(board ⊃ red ⊃ white) kept ≥ a few pixels apart, each band pixel needs only its own edge and
small patches around the vertices need their polygon's edges — the fast path; anything else
(touching polygons, chessboards) takes the general path, which evaluates every band pixel
against every polygon. `render_nested_stacks` draws several same-sized images of nested
layers (the two images of a stereo pair) as one canvas in one set of array operations — the
work is numpy's per-call overhead more than arithmetic, so a pair costs little more than one
image — with results identical to one `render_convex_layers` per image.

Pixel convention: OpenCV's — integer coordinates are pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

Array = np.ndarray


def clip_polygon_halfspace(P: Array, axis: int, bound: float, keep_below: bool) -> Array:
    """One Sutherland–Hodgman pass: polygon P (M, d) clipped to coordinate `axis` ≤ `bound`
    (`keep_below`) or ≥ `bound`; (0, d) when nothing is left."""
    v = P[:, axis]
    inside = v <= bound if keep_below else v >= bound
    if inside.all():
        return P
    if not inside.any():
        return np.zeros((0, P.shape[1]))
    out: list[Array] = []
    n = P.shape[0]
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        ia, ib = inside[i], inside[(i + 1) % n]
        if ia:
            out.append(a)
        if ia != ib:
            s = (bound - a[axis]) / (b[axis] - a[axis])
            out.append(a + s * (b - a))
    return np.array(out) if out else np.zeros((0, P.shape[1]))


def clip_polygon_rect(poly_uv: Array, x_min: float, y_min: float, x_max: float,
                      y_max: float) -> Array:
    """Sutherland–Hodgman clip of a 2-D polygon (M, 2) to an axis-aligned rectangle.

    Keeps fixed-point rasterisation in range when vertices project far outside the image.
    """
    P = np.asarray(poly_uv, dtype=float).reshape(-1, 2)
    for axis, bound, keep_below in ((0, x_min, False), (0, x_max, True), (1, y_min, False),
                                    (1, y_max, True)):
        if P.shape[0] == 0:
            break
        P = clip_polygon_halfspace(P, axis, bound, keep_below)
    return P


def _clip_to_grid(P: Array, width: int, height: int) -> Array:
    """A polygon (pixel coordinates relative to the grid) clipped to the grid ± 4 px."""
    lo = P.min(axis=0)
    hi = P.max(axis=0)
    if lo[0] >= -4.0 and lo[1] >= -4.0 and hi[0] <= width + 3.0 and hi[1] <= height + 3.0:
        return P
    if hi[0] < -4.0 or hi[1] < -4.0 or lo[0] > width + 3.0 or lo[1] > height + 3.0:
        return np.zeros((0, 2))
    return clip_polygon_rect(P, -4.0, -4.0, width + 3.0, height + 3.0)


def _halfplane_coverage(t: Array, a: Array, b: Array) -> Array:
    """Fraction of a unit pixel inside a half-plane whose edge is at signed distance t.

    t > 0 means the pixel centre is inside; a ≥ b ≥ 0 are |n_x|, |n_y| sorted (a² + b² = 1),
    broadcast against t. The covered fraction is the CDF of a·U₁ + b·U₂ (U ~ U(−½, ½)) at t:
    linear for |t| ≤ (a − b)/2, quadratic up to (a + b)/2, then 0 or 1.
    """
    hw = 0.5 * (a + b)
    tt = np.minimum(np.maximum(t, -hw), hw)  # np.clip has a much larger call overhead
    s = np.abs(tt)
    d = hw - s
    bb = np.maximum(b, 1e-9)  # b → 0: the quadratic zone vanishes, the linear one is exact
    g = np.where(s <= 0.5 * (a - b), s / a, 0.5 - d * d * (0.5 / (a * bb)))
    return 0.5 + np.copysign(g, tt)


def _signed_area2(Q: Array) -> float:
    """Twice the signed area of a polygon (M, 2); > 0 means clockwise on screen (y down)."""
    x, y = Q[:, 0], Q[:, 1]
    return float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


class _Edges:
    """All edges of a list of convex polygons, vectorised (edge-major layouts throughout).

    For edge e: start A[e], end B[e]; inward unit normal (nx, ny) and offset so that
    t = x·nx + y·ny + off is the signed distance of pixel centre (x, y), > 0 inside;
    a ≥ b the sorted |nx|, |ny|. `polygon[e]` is the edge's polygon; `table` holds the same
    five quantities as (5, M, K) arrays, polygon k's edges in column k, padded with edges that
    cover everything.
    """

    def __init__(self, polys: list[Array]) -> None:
        counts = np.array([len(p) for p in polys], dtype=np.intp)
        self.counts = counts
        self.starts = np.cumsum(counts) - counts
        self.polygon = np.repeat(np.arange(len(polys)), counts)
        A = np.concatenate(polys).astype(np.float64)
        nxt = np.arange(1, A.shape[0] + 1)
        nxt[self.starts + counts - 1] = self.starts
        B = A[nxt]
        cross = A[:, 0] * B[:, 1] - B[:, 0] * A[:, 1]
        self.area2 = np.add.reduceat(cross, self.starts)  # > 0: clockwise on screen
        sign = np.where(self.area2 > 0, 1.0, -1.0)[self.polygon]
        D = B - A
        L = np.hypot(D[:, 0], D[:, 1])
        ok = L > 1e-9
        Ls = np.where(ok, L, 1.0)
        nx = np.where(ok, -D[:, 1] / Ls * sign, 1.0)
        ny = np.where(ok, D[:, 0] / Ls * sign, 0.0)
        # A degenerate edge gets a far-away offset: it covers everything (factor 1).
        self.off = np.where(ok, -(A[:, 0] * nx + A[:, 1] * ny), 1e9)
        self.nx, self.ny = nx, ny
        anx, any_ = np.abs(nx), np.abs(ny)
        self.a = np.maximum(anx, any_)
        self.b = np.minimum(anx, any_)
        self.A, self.B, self.D = A, B, D

    @cached_property
    def table(self) -> Array:
        """(5, M, K): nx, ny, off, a, b of polygon k's edges in column k, padded (M = most
        edges of any polygon) with edges that cover everything."""
        M, K = int(self.counts.max()), len(self.counts)
        table = np.empty((5, M, K))
        table[0], table[1], table[2], table[3], table[4] = 1.0, 0.0, 1e9, 1.0, 0.0
        slot = np.arange(self.A.shape[0]) - self.starts[self.polygon]
        table[:, slot, self.polygon] = np.stack([self.nx, self.ny, self.off, self.a, self.b])
        return table

    def band_pixels(self, width: int, height: int, row0: Array | None = None
                    ) -> tuple[Array, Array, Array, Array]:
        """(flat index, edge, x, y) of every pixel an edge can partly cover.

        Per edge, along its major axis every pixel from one end to the other (±1 beyond), and
        across it the three pixels nearest to the line: a pixel touches a line of slope ≤ 1
        only if its centre is within 1 px of it along the minor axis. Duplicates are harmless.
        (x, y) are on the polygon's width × height grid; the flat index is
        (y + row0[polygon])·width + x, the grid's rows starting at row0 of a taller canvas
        (row0 None: 0).
        """
        A, B, D = self.A, self.B, self.D
        horiz = np.abs(D[:, 0]) >= np.abs(D[:, 1])
        maj_a = np.where(horiz, A[:, 0], A[:, 1])
        min_a = np.where(horiz, A[:, 1], A[:, 0])
        maj_b = np.where(horiz, B[:, 0], B[:, 1])
        dmaj = np.where(horiz, D[:, 0], D[:, 1])
        dmin = np.where(horiz, D[:, 1], D[:, 0])
        ok = np.abs(dmaj) > 1e-12
        slope = dmin / np.where(ok, dmaj, 1.0)
        lo = np.floor(np.minimum(maj_a, maj_b)) - 1.0
        hi = np.ceil(np.maximum(maj_a, maj_b)) + 1.0
        counts = np.where(ok, hi - lo + 1.0, 0.0).astype(np.intp)
        total = int(counts.sum())
        if total == 0:
            z = np.zeros(0, np.intp)
            return z, z, z.astype(float), z.astype(float)
        eid = np.repeat(np.arange(counts.size), counts)
        u = np.arange(total) + np.repeat(lo - (np.cumsum(counts) - counts), counts)
        vc = np.rint(np.repeat(min_a - maj_a * slope, counts) + u * np.repeat(slope, counts))
        v3 = np.concatenate([vc - 1.0, vc, vc + 1.0])
        u3 = np.concatenate([u, u, u])
        h3 = np.tile(np.repeat(horiz, counts), 3)
        xs = np.where(h3, u3, v3)
        ys = np.where(h3, v3, u3)
        eid3 = np.tile(eid, 3)
        lo_xy = np.minimum(A.min(axis=0), B.min(axis=0))
        hi_xy = np.maximum(A.max(axis=0), B.max(axis=0))
        if not (lo_xy[0] >= 3 and lo_xy[1] >= 3 and hi_xy[0] <= width - 4
                and hi_xy[1] <= height - 4):
            keep = (xs >= 0) & (xs < width) & (ys >= 0) & (ys < height)
            xs, ys, eid3 = xs[keep], ys[keep], eid3[keep]
        rows = ys if row0 is None else ys + row0[self.polygon[eid3]]
        return (rows * width + xs).astype(np.intp), eid3, xs, ys

    def coverage(self, xs: Array, ys: Array) -> Array:
        """(K, N) area coverage of pixels (xs, ys) by each of the K polygons.

        Per polygon, the product of its edges' half-plane coverages: exact wherever a single
        edge crosses the pixel, a close approximation in the pixel or two at a corner. Only
        the (edge, pixel) pairs within reach of the edge get the closed form; the rest are 0/1.
        """
        x = np.asarray(xs, dtype=np.float64).ravel()
        y = np.asarray(ys, dtype=np.float64).ravel()
        T = np.outer(self.nx, x) + np.outer(self.ny, y) + self.off[:, None]  # (E, N)
        F = _coverage_from_distance(T, self.a, self.b)
        return np.multiply.reduceat(F, self.starts, axis=0)

    def corner_patch_radius(self) -> int:
        """Half-size of the square around each vertex where two edges of a polygon interact.

        A pixel centred within 1.5 px of edge i (its band) is also within reach (0.71 px) of
        the adjacent edge j only if it is within (0.71 + 1.5|cos α|)/sin α of the vertex, α the
        interior angle; 1 px is added for rounding of the patch centre.
        """
        prv = np.arange(-1, self.A.shape[0] - 1)
        prv[self.starts] = self.starts + self.counts - 1
        L = np.hypot(self.D[:, 0], self.D[:, 1])
        d = self.D / np.where(L > 1e-12, L, 1.0)[:, None]
        dp = d[prv]
        cos_a = -(dp[:, 0] * d[:, 0] + dp[:, 1] * d[:, 1])
        sin_a = np.abs(dp[:, 0] * d[:, 1] - dp[:, 1] * d[:, 0])
        if float(sin_a.min()) < 1e-3:
            return 1000
        return int(np.ceil(float(((0.71 + 1.5 * np.abs(cos_a)) / sin_a).max()))) + 1

    def block_extents(self) -> tuple[Array, Array]:
        """(width (K,), gap (K, K)) from one table of edge-line distances of all vertices.

        width[k]: polygon k's smallest width (min over its edges of the farthest own vertex);
        gap[j, k]: the smallest signed distance of polygon k's vertices to polygon j's edge
        lines — for nested convex polygons (k inside j) the distance between the boundaries.
        """
        A = self.A
        Tm = np.outer(self.nx, A[:, 0]) + np.outer(self.ny, A[:, 1]) + self.off[:, None]
        per_poly_max = np.maximum.reduceat(Tm, self.starts, axis=1)  # (E, K)
        own = per_poly_max[np.arange(A.shape[0]), self.polygon]
        width = np.minimum.reduceat(own, self.starts)
        gap = np.minimum.reduceat(np.minimum.reduceat(Tm, self.starts, axis=1), self.starts,
                                  axis=0)
        return width, gap


def _nested_fast_colours(
    edges: _Edges, band: tuple[Array, Array, Array, Array], radius: int, width: int,
    height: int, row0: Array | None = None,
) -> list[tuple[Array, Array, Array]]:
    """Colours of the edge pixels of well-separated nested polygons, cheaply.

    A pixel near polygon k's boundary is wholly inside polygons < k and outside those > k,
    so its colour is outside[:, k] + coverage_k·step[:, k]. Along an edge only that edge
    matters (one distance per pixel); within `radius` of a vertex the product over the
    polygon's edges is evaluated on a small square patch, written after (over) the bands.
    Returns [(flat pixel indices, coverage, polygon)] in write order (grids and `row0` as in
    `_Edges.band_pixels`).
    """
    idx, eid, xs, ys = band
    t = xs * edges.nx[eid] + ys * edges.ny[eid] + edges.off[eid]
    cov = _halfplane_coverage(t, edges.a[eid], edges.b[eid])
    pid = edges.polygon[eid]

    # Corner patches: every vertex is the start A[e] of exactly one edge e.
    r = np.arange(-radius, radius + 1, dtype=np.float64)
    cx = (np.rint(edges.A[:, 0])[:, None] + np.tile(r, r.size)).ravel()  # (V·P,)
    cy = (np.rint(edges.A[:, 1])[:, None] + np.repeat(r, r.size)).ravel()
    pv = np.repeat(edges.polygon, r.size * r.size)
    keep = (cx >= 0) & (cx < width) & (cy >= 0) & (cy < height)
    cx, cy, pv = cx[keep], cy[keep], pv[keep]
    nx, ny, off, a, b = (tab.take(pv, axis=1) for tab in edges.table)  # (M, Np)
    T = nx * cx + ny * cy + off
    F = (T > 0.0).astype(np.float64)
    m, q = np.nonzero(np.abs(T) < 0.5 * (a + b))
    if m.size:
        F[m, q] = _halfplane_coverage(T[m, q], a[m, q], b[m, q])
    rows = cy if row0 is None else cy + row0[pv]
    pidx = (rows * width + cx).astype(np.intp)
    return [(idx, cov, pid), (pidx, F.prod(axis=0), pv)]


def _coverage_from_distance(T: Array, a: Array, b: Array) -> Array:
    """Half-plane coverage for a (E, N) table of signed distances; a, b are per edge (E,)."""
    F = (T > 0.0).astype(np.float64)
    r, c = np.nonzero(np.abs(T) < (0.5 * (a + b))[:, None])
    if r.size:
        F[r, c] = _halfplane_coverage(T[r, c], a[r], b[r])
    return F


def coverage_at(poly_uv: Array, xs: Array, ys: Array) -> Array:
    """Exact-edge area coverage of pixels (xs, ys) by one convex polygon (M, 2), float64.

    The reference the fast rasteriser is tested against (it evaluates every pixel given).
    """
    Q = np.asarray(poly_uv, dtype=float).reshape(-1, 2)
    xb, yb = np.broadcast_arrays(np.asarray(xs, float), np.asarray(ys, float))
    return _Edges([Q]).coverage(xb, yb)[0].reshape(xb.shape)


_LUT_LEVELS = 4096  # coverage steps of the uint8 colour table (≤ 0.03 grey levels apart)
_LUTS: dict[bytes, Array] = {}


def _colour_table(outside: Array, step: Array) -> Array:
    """(C, K·L) uint8: rounded outside[c, k] + (j/(L−1))·step[c, k] at column k·L + j.

    Cached per colour set (the scene's colours rarely change)."""
    key = outside.tobytes() + step.tobytes()
    lut = _LUTS.get(key)
    if lut is None:
        if len(_LUTS) > 32:
            _LUTS.clear()
        f = np.linspace(0.0, 1.0, _LUT_LEVELS)
        vals = outside[:, :, None] + step[:, :, None] * f[None, None, :]  # (C, K, L)
        lut = np.clip(np.rint(vals), 0, 255).astype(np.uint8).reshape(outside.shape[0], -1)
        _LUTS[key] = lut
    return lut


FIX_BITS = 8  # fractional bits of the fixed-point vertices given to cv2.fillConvexPoly

_TEMPLATES: dict[tuple[int, int, tuple[float, ...], str], Array] = {}


def _uniform_image(width: int, height: int, base: tuple[float, ...], dtype: type) -> Array:
    """A fresh height×width×C image filled with `base` (templates cached: numpy's broadcast
    fill over a 3-wide last axis is an order of magnitude slower than a copy)."""
    key = (width, height, tuple(float(v) for v in base), np.dtype(dtype).str)
    tmpl = _TEMPLATES.get(key)
    if tmpl is None:
        if len(_TEMPLATES) > 64:
            _TEMPLATES.clear()
        tmpl = cv2.merge([np.full((height, width), v, dtype=dtype) for v in key[2]])
        tmpl = tmpl.reshape(height, width, len(base))
        _TEMPLATES[key] = tmpl
    return tmpl.copy()


@dataclass(frozen=True)
class _Layer:
    """One polygon to draw, in the pixel coordinates of its grid (image) `grid`."""

    raw: Array  # (M, 2) as given (minus the canvas origin)
    clipped: Array  # raw clipped to the grid ± 4 px (`raw` itself when inside)
    grid: int
    fill: Array  # (C,) interior colour
    outside: Array  # (C,) colour just outside it when layers are nested: the previous fill
    inc: Array  # (C,) colour added per unit of its coverage


def _layers(polygons: list[Array], fills: list[tuple[float, ...]],
            increments: list[tuple[float, ...]] | None, base_v: Array,
            origin: tuple[int, int], width: int, height: int, grid: int = 0
            ) -> tuple[list[_Layer], bool]:
    """The drawable polygons of one grid, and whether every polygon given is one of them
    (a polygon with < 3 finite vertices, or nothing left on the grid, is not drawn)."""
    C = base_v.size
    fill_v = [np.asarray(f, dtype=np.float64).reshape(C) for f in fills]
    outside = [base_v] + fill_v[:-1]
    if increments is None:
        inc_v = [f - p for f, p in zip(fill_v, outside, strict=True)]
    else:
        inc_v = [np.asarray(i, dtype=np.float64).reshape(C) for i in increments]
    o = np.array(origin, dtype=np.float64)
    out: list[_Layer] = []
    for k, poly in enumerate(polygons):
        P = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        if P.shape[0] < 3 or not np.all(np.isfinite(P)):
            continue
        P = P - o
        Q = _clip_to_grid(P, width, height)
        if Q.shape[0] < 3 or abs(_signed_area2(Q)) < 1e-9:
            continue
        out.append(_Layer(P, Q, grid, fill_v[k], outside[k], inc_v[k]))
    return out, len(out) == len(polygons)


def _paint_interiors(grids: list[Array], layers: list[_Layer]) -> None:
    """cv2.fillConvexPoly of every layer's interior (fixed point, `FIX_BITS` bits)."""
    for L in layers:
        pts = np.rint(L.clipped * (1 << FIX_BITS)).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillConvexPoly(grids[L.grid], pts, tuple(float(v) for v in L.fill), cv2.LINE_8,
                           FIX_BITS)


def _fast_radius(edges: _Edges, layers: list[_Layer]) -> int | None:
    """The corner-patch radius of the nested fast path, or None where it is not exact: a
    corner too sharp, a layer narrower than two patches, or consecutive layers of a grid
    closer than a patch (their bands would interact)."""
    radius = edges.corner_patch_radius()
    if radius > 6:
        return None
    poly_width, gap = edges.block_extents()
    if any(L.raw is not L.clipped for L in layers):
        gap = _Edges([L.raw for L in layers]).block_extents()[1]
    separated = all(gap[k - 1, k] >= radius + 2.0 for k in range(1, len(layers))
                    if layers[k].grid == layers[k - 1].grid)
    return radius if separated and float(poly_width.min()) >= 2.0 * radius + 4.0 else None


def _write_fast(flat: Array, C: int, edges: _Edges, band: tuple[Array, Array, Array, Array],
                radius: int, layers: list[_Layer], width: int, height: int,
                row0: Array | None = None) -> None:
    """Edge pixels of nested layers: outside + coverage · increment of their own layer
    (uint8: from a colour table in 1/4095 coverage steps)."""
    outside = np.array([L.outside for L in layers]).T  # (C, K)
    step = np.array([L.inc for L in layers]).T
    lut = _colour_table(outside, step) if flat.dtype == np.uint8 else None
    for idx, cov, pid in _nested_fast_colours(edges, band, radius, width, height, row0):
        pos = idx * C
        if lut is not None:
            j = (cov * (_LUT_LEVELS - 1) + 0.5).astype(np.intp) + pid * _LUT_LEVELS
            for c in range(C):
                flat[pos + c] = lut[c].take(j)
        else:
            for c in range(C):
                flat[pos + c] = outside[c][pid] + cov * step[c][pid]


def _write_general(flat: Array, C: int, edges: _Edges, band: tuple[Array, Array, Array, Array],
                   layers: list[_Layer], base_v: Array) -> None:
    """Edge pixels of any layout: base + Σ_k coverage_k · increment_k over every layer."""
    idx, _, xs, ys = band
    cov = edges.coverage(xs, ys)  # (K, N)
    colour = base_v[:, None] + np.array([L.inc for L in layers]).T @ cov
    if flat.dtype == np.uint8:
        colour = np.clip(colour + 0.5, 0, 255)
    pos = idx * C
    for c in range(C):
        flat[pos + c] = colour[c]


def render_convex_layers(
    width: int,
    height: int,
    origin: tuple[int, int],
    base: tuple[float, ...],
    polygons: list[Array],
    fills: list[tuple[float, ...]],
    increments: list[tuple[float, ...]] | None = None,
    dtype: type = np.float32,
) -> Array:
    """Draw convex polygons on a uniform canvas with exact-area edges.

    The canvas (height × width × C, C = len(base), float32 or uint8) covers pixel coordinates
    starting at `origin`. Polygon k (pixel coordinates, either winding, vertices anywhere) is
    drawn in order, its interior painted `fills[k]`; a pixel near any edge gets
    base + Σ_k coverage_k · increments[k]. Two layouts are exact this way:

    * nested layers (each polygon inside the previous one, e.g. board ⊃ red ⊃ white):
      leave `increments` None (it is then fills[k] − fills[k−1]);
    * disjoint polygons on a background (chessboard squares): increments[k] = fills[k] − base.

    Interiors are filled by cv2.fillConvexPoly (fixed point, `FIX_BITS` fractional bits);
    every pixel an edge can touch is then recomputed analytically, so the fill's rounding of
    the boundary never shows. Work ∝ perimeter, not area. Nested layers whose boundaries stay
    ≥ 3 px apart take a fast path that evaluates each pixel against its own polygon only.
    """
    C = len(base)
    image = _uniform_image(width, height, base, dtype)
    base_v = np.asarray(base, dtype=np.float64)
    layers, complete = _layers(polygons, fills, increments, base_v, origin, width, height)
    if not layers:
        return image
    _paint_interiors([image], layers)
    edges = _Edges([L.clipped for L in layers])
    band = edges.band_pixels(width, height)
    if band[0].size == 0:
        return image
    radius = _fast_radius(edges, layers) if increments is None and complete else None
    if radius is not None:
        _write_fast(image.reshape(-1), C, edges, band, radius, layers, width, height)
    else:
        _write_general(image.reshape(-1), C, edges, band, layers, base_v)
    return image


def render_nested_stacks(
    width: int,
    height: int,
    origin: tuple[int, int],
    base: tuple[float, ...],
    stacks: list[list[Array]],
    fills: list[tuple[float, ...]],
    dtype: type = np.uint8,
) -> list[Array]:
    """`render_convex_layers` of nested layers for several images at once (a stereo pair).

    Image i shows the polygons `stacks[i]` (each stack nested as `fills` says). When every
    stack qualifies for the nested fast path, all images are drawn as the row blocks of one
    canvas by one set of array operations on their edges (each image in its own pixel
    coordinates, so every value is computed exactly as for that image alone; the shared
    corner-patch radius only re-evaluates pixels where a single edge acts, which the product
    of the polygon's edges gives identically). Otherwise each image is rendered on its own.
    Returns the images (row blocks of the canvas: C-contiguous views).
    """
    C = len(base)
    base_v = np.asarray(base, dtype=np.float64)
    layers: list[_Layer] = []
    complete = True
    for i, polys in enumerate(stacks):
        lay, whole = _layers(polys, fills, None, base_v, origin, width, height, i)
        layers += lay
        complete = complete and whole
    edges = _Edges([L.clipped for L in layers]) if complete and layers else None
    radius = _fast_radius(edges, layers) if edges is not None else None
    if edges is None or radius is None:
        return [render_convex_layers(width, height, origin, base, polys, fills, dtype=dtype)
                for polys in stacks]
    canvas = _uniform_image(width, height * len(stacks), base, dtype)
    grids = [canvas[i * height:(i + 1) * height] for i in range(len(stacks))]
    _paint_interiors(grids, layers)
    row0 = np.array([float(L.grid * height) for L in layers])
    band = edges.band_pixels(width, height, row0)
    if band[0].size:
        _write_fast(canvas.reshape(-1), C, edges, band, radius, layers, width, height, row0)
    return grids
