"""Seed 003's landing pad: a dark square carrying a white "H" and a small white marker square —
known to both sides (the simulator draws it, the ground station knows its geometry).

The seed lands on a pad "with a known geometry", its features "corners on the typical 'H'
pattern" (§6.1); it gives no dimensions, so these are chosen here (docs/seed003_landing.md,
"Landing pad"):

* **Pad**: a dark square of side 0.6 m on lighter ground; its 4 corners are features.
  0.6 m because the whole pad must be in the *reference image* taken at the desired pose: from
  1 m above it (the hover point of the flatness tests) the default 640×480, 60° camera sees
  1.15 × 0.87 m, which leaves 74 px on the short side (≈ 13 cm of offset or 7° of tilt).
* **H**: white, 0.36 m tall (bars along the pad's x axis) and 0.28 m wide, stroke 0.08 m (bars
  and crossbar alike): 12 corners. At 6 m (the seed's start, 5 m above a 1 m hover point) the
  stroke is still 7.4 px.
* **Marker**: a white square of side 0.08 m beside the right bar, toward the pad's front,
  centred at (0.10, 0.22) m: 4 corners. The H alone is symmetric under a half turn, so
  corners would match the wrong ones after a 180° yaw; the marker is not (nor is the pattern
  mirror-symmetric), which makes the correspondence unique at every yaw. Its gaps to the bar
  and to the pad's edge (0.04 m, 3.7 px at 6 m) are the pattern's smallest clearance.

Pad frame P (the landing's inertial frame of seed 003 ch. 5–6, NED-like): origin at the pad's
centre on the ground, x_P to the pad's front, y_P to its right, z_P **down** into the ground,
so the plane's normal pointing away from a camera above it is n_F = e3 and a camera at
height h has d = h. The pad lies in the world (NED, ground at z = 0) at `centre_m`, turned by
`yaw_rad` about z.

Contract order of the 20 features (detection and correspondence share it): border corners
0–3, H corners 4–15, marker corners 16–19; each polygon clockwise as seen from above (from
its front-left corner: front-left, front-right, …), so a camera looking down draws them
clockwise on screen. The H's corners run from the front end of its left bar:
(front-left outer, front of the left bar's inner side, the two reflex corners above the
crossbar, …) — convex/reflex pattern C C R R C C C C R R C C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

BORDER = slice(0, 4)
H_CORNERS = slice(4, 16)
MARKER = slice(16, 20)
N_FEATURES = 20

#: Convex (True) / reflex (False) pattern of the H's 12 corners in contract order.
H_CONVEX_PATTERN = (True, True, False, False, True, True, True, True, False, False, True, True)


@dataclass(frozen=True)
class LandingPadGeometry:
    """Sizes (m) of the pad, its H and its marker, and the pad's placement in the world."""

    side_m: float = 0.60
    h_height_m: float = 0.36
    h_width_m: float = 0.28
    stroke_m: float = 0.08
    marker_side_m: float = 0.08
    marker_centre_m: tuple[float, float] = (0.10, 0.22)
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        vals = dict(side_m=self.side_m, h_height_m=self.h_height_m, h_width_m=self.h_width_m,
                    stroke_m=self.stroke_m, marker_side_m=self.marker_side_m)
        for name, v in vals.items():
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"landing pad {name} must be > 0, got {v}")
        if not 2 * self.stroke_m < self.h_width_m:
            raise ValueError("landing pad: the H's two bars (2·stroke_m) must be narrower "
                             "than h_width_m")
        if not self.stroke_m < self.h_height_m:
            raise ValueError("landing pad: stroke_m must be below h_height_m")
        if not max(self.h_width_m, self.h_height_m) < self.side_m:
            raise ValueError("landing pad: the H must lie inside the pad (h_width_m, "
                             "h_height_m < side_m)")
        if len(self.centre_m) != 3 or len(self.marker_centre_m) != 2:
            raise ValueError("landing pad: centre_m is (x, y, z), marker_centre_m is (x, y)")
        if self.clearance_m() <= 0:
            raise ValueError("landing pad: the marker must lie inside the pad, clear of the H")

    def scaled(self, factor: float) -> LandingPadGeometry:
        """The same pattern with every length multiplied by `factor` (placement unchanged).

        E.g. `scaled(1 / 0.6)` is a 1 m pad: its features subtend 1.7× the angle from the same
        height, and the homography's errors shrink about with its square (docs/
        seed003_landing.md), but it fits a 640×480, 60° view only from ≥ 1.2 m.
        """
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"landing pad scale factor must be > 0, got {factor}")
        mx, my = self.marker_centre_m
        return LandingPadGeometry(
            side_m=self.side_m * factor, h_height_m=self.h_height_m * factor,
            h_width_m=self.h_width_m * factor, stroke_m=self.stroke_m * factor,
            marker_side_m=self.marker_side_m * factor,
            marker_centre_m=(mx * factor, my * factor), centre_m=self.centre_m,
            yaw_rad=self.yaw_rad)

    # -- the pattern in the pad frame ----------------------------------------------------------
    def border_pad(self) -> np.ndarray:
        """The pad's 4 corners (4, 3) in the pad frame, clockwise from above, front-left first."""
        a = self.side_m / 2.0
        return _xy([(a, -a), (a, a), (-a, a), (-a, -a)])

    def h_pad(self) -> np.ndarray:
        """The H's 12 corners (12, 3) in the pad frame, in contract order."""
        x_o, x_i = self.h_height_m / 2.0, self.stroke_m / 2.0  # bar ends, crossbar edges
        y_o, y_i = self.h_width_m / 2.0, self.h_width_m / 2.0 - self.stroke_m  # bar sides
        return _xy([(x_o, -y_o), (x_o, -y_i), (x_i, -y_i), (x_i, y_i), (x_o, y_i), (x_o, y_o),
                    (-x_o, y_o), (-x_o, y_i), (-x_i, y_i), (-x_i, -y_i), (-x_o, -y_i),
                    (-x_o, -y_o)])

    def marker_pad(self) -> np.ndarray:
        """The marker's 4 corners (4, 3) in the pad frame, clockwise from above."""
        mx, my = self.marker_centre_m
        s = self.marker_side_m / 2.0
        return _xy([(mx + s, my - s), (mx + s, my + s), (mx - s, my + s), (mx - s, my - s)])

    def features_pad(self) -> np.ndarray:
        """All 20 features (20, 3) in the pad frame, contract order (border, H, marker)."""
        return np.vstack([self.border_pad(), self.h_pad(), self.marker_pad()])

    def clearance_m(self) -> float:
        """The smallest gap (m) between the marker and the H or the pad's edge (> 0 when valid).

        With the H's stroke, this is the narrowest structure a detector has to resolve.
        """
        mx, my = self.marker_centre_m
        s = self.marker_side_m / 2.0
        a = self.side_m / 2.0
        to_edge = min(a - abs(mx) - s, a - abs(my) - s)
        # the marker is clear of the H's bounding box on at least one axis
        dx = abs(mx) - s - self.h_height_m / 2.0
        dy = abs(my) - s - self.h_width_m / 2.0
        clear_of_h = max(dx, dy)
        if clear_of_h <= 0:  # inside the H's box: must sit in a notch, clear of bars/crossbar
            y_in = self.h_width_m / 2.0 - self.stroke_m
            notch_x = abs(mx) - s - self.stroke_m / 2.0
            notch_y = y_in - (abs(my) + s)
            clear_of_h = min(notch_x, notch_y)
        return float(min(to_edge, clear_of_h))

    # -- placement -------------------------------------------------------------------------------
    def R_world_pad(self) -> np.ndarray:
        """Rotation pad frame → world (NED): the pad's yaw about z."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def features_world(self) -> np.ndarray:
        """The 20 features (20, 3) in the world (NED), contract order."""
        return self.features_pad() @ self.R_world_pad().T + np.asarray(self.centre_m, float)

    @property
    def n_F(self) -> np.ndarray:
        """The pad plane's unit normal in the world, pointing away from a camera above (e3)."""
        return np.array([0.0, 0.0, 1.0])

    def distance_to_plane(self, p_world: np.ndarray) -> float:
        """d = −n_Fᵀ(p − centre): a point's height above the pad plane (> 0 above it)."""
        p = np.asarray(p_world, float).reshape(3) - np.asarray(self.centre_m, float)
        return float(-self.n_F @ p)


def _xy(pts: list[tuple[float, float]]) -> np.ndarray:
    return np.array([(x, y, 0.0) for x, y in pts], dtype=float)
