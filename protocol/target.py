"""The experiment's target: a red rectangle holding a smaller white one, same centre and
orientation, on a white board (seed 000, section VII) — known to both sides.

The simulator draws it; the ground station knows its geometry (as the paper's PC knew "the
dimension is well known") and where it stands in the scenario, never the aircraft's truth.

Target frame T: origin at the common centre, X_T to the right and Y_T up *as seen from the
front*, Z_T out of the board toward the viewer. Vertex order (the contract detection and pose
fitting share): outer rectangle top-left, top-right, bottom-right, bottom-left as seen from the
front, then the inner rectangle in the same order — 8 points.

Default placement: the board stands in the scenario plane y = 0 facing +y, its centre at
(0, 0, 0.60) m, so the hover point (0, 1.40, 0.60) m is 1.40 m in front of it.
Defaults (outer 0.40 × 0.30 m, inner 0.20 × 0.15 m, board 0.80 × 0.60 m) keep every vertex
inside a 320×240, f = 300 px image from the hover point with margin for the start offset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Columns: X_T, Y_T, Z_T expressed in the scenario frame (X_T = −x, Y_T = z, Z_T = y).
DEFAULT_R_WORLD_TARGET = ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0))


@dataclass(frozen=True)
class TargetGeometry:
    """Sizes (m) of the two rectangles and the board, and the target's pose in the scenario."""

    outer_width_m: float = 0.40
    outer_height_m: float = 0.30
    inner_width_m: float = 0.20
    inner_height_m: float = 0.15
    board_width_m: float = 0.80
    board_height_m: float = 0.60
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.60)
    # Rotation target → scenario frame, given as its three columns (X_T, Y_T, Z_T).
    rotation: tuple[tuple[float, float, float], ...] = field(default=DEFAULT_R_WORLD_TARGET)

    def __post_init__(self) -> None:
        if not (0 < self.inner_width_m < self.outer_width_m < self.board_width_m):
            raise ValueError("target widths must satisfy 0 < inner < outer < board")
        if not (0 < self.inner_height_m < self.outer_height_m < self.board_height_m):
            raise ValueError("target heights must satisfy 0 < inner < outer < board")

    def vertices_target(self) -> np.ndarray:
        """The 8 vertices in the target frame, (8, 3), in the contract order."""
        pts = []
        for w, h in ((self.outer_width_m, self.outer_height_m),
                     (self.inner_width_m, self.inner_height_m)):
            a, b = w / 2.0, h / 2.0
            pts += [(-a, b, 0.0), (a, b, 0.0), (a, -b, 0.0), (-a, -b, 0.0)]
        return np.array(pts, dtype=float)

    def R_world_target(self) -> np.ndarray:
        """Rotation target frame → scenario frame (3×3); `rotation` holds its columns."""
        return np.column_stack([np.asarray(c, dtype=float) for c in self.rotation])

    def vertices_world(self) -> np.ndarray:
        """The 8 vertices in the scenario frame, (8, 3)."""
        return self.vertices_target() @ self.R_world_target().T + np.asarray(self.centre_m)
