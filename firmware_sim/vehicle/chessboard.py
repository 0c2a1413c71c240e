"""A printed chessboard seen by the stereo rig — the calibration target (Zhang's method).

Board frame: origin at the first inner corner, X along a row of inner corners, Y along a
column, Z = X × Y (into the board when X points right and Y down in the image, as OpenCV
expects). `pattern` = (cols, rows) of inner corners, so the board has (cols + 1) × (rows + 1)
squares — the square at the origin's upper-left is black — inside a white quiet zone one square
wide (cv2.findChessboardCorners needs it). Rendered with the same exact-area rasteriser as the
target scene, in grey levels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.scene import (
    finish_distortion,
    ideal_canvas_geometry,
    project_polygon,
    render_convex_layers,
)
from firmware_sim.vehicle.stereo_rig import StereoRig

Array = np.ndarray


@dataclass(frozen=True)
class Chessboard:
    """Pattern (cols, rows) of inner corners, square size (m), grey levels."""

    pattern: tuple[int, int] = (9, 6)
    square_m: float = 0.025
    margin_squares: float = 1.0
    black: float = 20.0
    white: float = 235.0
    background: float = 128.0

    def __post_init__(self) -> None:
        if len(self.pattern) != 2 or min(self.pattern) < 2:
            raise ValueError("chessboard pattern must be (cols, rows) with both >= 2")
        if self.square_m <= 0 or self.margin_squares < 0:
            raise ValueError("chessboard square size must be > 0 and margin >= 0")

    def object_points(self) -> Array:
        """Inner corners (cols·rows, 3) in the board frame, findChessboardCorners' order."""
        cols, rows = self.pattern
        g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * self.square_m
        return np.hstack([g, np.zeros((cols * rows, 1))])

    def squares_board(self) -> list[Array]:
        """The black squares, each (4, 3) in the board frame."""
        cols, rows = self.pattern
        s = self.square_m
        out = []
        for j in range(-1, rows):
            for i in range(-1, cols):
                if (i + j) % 2 == 0:
                    out.append(np.array([(i * s, j * s, 0.0), ((i + 1) * s, j * s, 0.0),
                                         ((i + 1) * s, (j + 1) * s, 0.0),
                                         (i * s, (j + 1) * s, 0.0)]))
        return out

    def paper_board(self) -> Array:
        """The white sheet (4, 3) in the board frame, squares plus the quiet zone."""
        cols, rows = self.pattern
        s = self.square_m
        m = (1.0 + self.margin_squares) * s
        x0, y0, x1, y1 = -m, -m, cols * s + m - s, rows * s + m - s
        return np.array([(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)])


def render_chessboard(
    camera: PinholeCamera,
    board: Chessboard,
    R_world_board: Array,
    t_world_board: Array,
    R_world_body: Array,
    p_world_body: Array,
) -> Array:
    """Grey uint8 image (height × width) of the chessboard placed at (R, t) in the world."""
    Rb = np.asarray(R_world_board, dtype=float)
    tb = np.asarray(t_world_board, dtype=float).reshape(3)

    def poly(P: Array) -> Array:
        return project_polygon(camera, P @ Rb.T + tb, R_world_body, p_world_body)

    w, h, origin = ideal_canvas_geometry(camera)
    squares = [poly(q) for q in board.squares_board()]
    polys = [poly(board.paper_board())] + squares
    fills = [(board.white,)] + [(board.black,)] * len(squares)
    incs = [(board.white - board.background,)] + [(board.black - board.white,)] * len(squares)
    img = render_convex_layers(w, h, origin, (board.background,), polys, fills, incs,
                               dtype=np.float32)
    img = finish_distortion(camera, img, origin)
    return np.rint(np.clip(img.reshape(img.shape[0], img.shape[1]), 0, 255)).astype(np.uint8)


def render_chessboard_pair(
    rig: StereoRig,
    board: Chessboard,
    R_world_board: Array,
    t_world_board: Array,
    R_world_body: Array | None = None,
    p_world_body: Array | None = None,
) -> tuple[Array, Array]:
    """(left, right) grey images of the chessboard; the body at the origin by default."""
    R_wb = np.eye(3) if R_world_body is None else R_world_body
    p_wb = np.zeros(3) if p_world_body is None else p_world_body
    return (render_chessboard(rig.left, board, R_world_board, t_world_board, R_wb, p_wb),
            render_chessboard(rig.right, board, R_world_board, t_world_board, R_wb, p_wb))
