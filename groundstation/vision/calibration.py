"""Stereo calibration of the rig: intrinsics K1, D1, K2, D2 and extrinsics R, T.

The layout is the one `cv2.stereoCalibrate` users know: a point X_L in the left camera frame
is X_R = R·X_L + T in the right camera frame. Optionally the left camera's mounting on the
aircraft body (R_BL, T_BL: X_B = R_BL·X_L + T_BL), which the ground station needs to turn the
camera's pose into the aircraft's position.

Also here: reading and writing calibrations as OpenCV FileStorage YAML (`save_calibration`,
`load_calibration`) and estimating one from chessboard views (`calibrate_stereo`, Zhang's
method — the paper's reference [22] — through cv2.calibrateCamera and cv2.stereoCalibrate).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

# The dataclass lives in `protocol` (both sides use it: the simulator states its rig, the
# ground station reads it); it is re-exported here where OpenCV users look for it.
from protocol.stereo_calibration import StereoCalibration

__all__ = ["StereoCalibration", "CalibrationError", "save_calibration", "load_calibration",
           "calibrate_stereo"]


# --------------------------------------------------------------------------------------------
# Files: OpenCV FileStorage YAML, the format `cv2.stereoCalibrate` users already keep
# --------------------------------------------------------------------------------------------

_MATRIX_SHAPES = {"K1": (3, 3), "K2": (3, 3), "R": (3, 3)}
_VECTOR_SIZES = {"T": (3,), "D1": (4, 5, 8, 12, 14), "D2": (4, 5, 8, 12, 14)}


class CalibrationError(ValueError):
    """A calibration file is missing, unreadable or inconsistent; the message names the key."""


def save_calibration(path: str | Path, calib: StereoCalibration) -> None:
    """Write `calib` as an OpenCV FileStorage YAML file (keys K1, D1, K2, D2, R, T,
    image_width, image_height, and R_BL, T_BL when the mount is known).

    The same file can be read by C++/Python OpenCV programs with cv::FileStorage.
    """
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
    if not fs.isOpened():
        raise CalibrationError(f"cannot write calibration file {path}")
    try:
        fs.write("image_width", int(calib.image_size[0]))
        fs.write("image_height", int(calib.image_size[1]))
        fs.write("K1", np.asarray(calib.K1, dtype=np.float64).reshape(3, 3))
        fs.write("D1", np.asarray(calib.D1, dtype=np.float64).reshape(1, -1))
        fs.write("K2", np.asarray(calib.K2, dtype=np.float64).reshape(3, 3))
        fs.write("D2", np.asarray(calib.D2, dtype=np.float64).reshape(1, -1))
        fs.write("R", np.asarray(calib.R, dtype=np.float64).reshape(3, 3))
        fs.write("T", np.asarray(calib.T, dtype=np.float64).reshape(3, 1))
        if calib.R_BL is not None and calib.T_BL is not None:
            fs.write("R_BL", np.asarray(calib.R_BL, dtype=np.float64).reshape(3, 3))
            fs.write("T_BL", np.asarray(calib.T_BL, dtype=np.float64).reshape(3, 1))
    finally:
        fs.release()


def _read_matrix(fs: cv2.FileStorage, key: str, path: str, required: bool) -> np.ndarray | None:
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        if required:
            raise CalibrationError(f"calibration file {path}: missing key '{key}'")
        return None
    try:
        mat = node.mat() if node.isMap() else None
    except cv2.error:  # e.g. rows·cols does not match the data
        mat = None
    if mat is None:
        raise CalibrationError(f"calibration file {path}: key '{key}' is not a matrix")
    mat = np.asarray(mat, dtype=np.float64)
    if not np.all(np.isfinite(mat)):
        raise CalibrationError(f"calibration file {path}: key '{key}' has non-finite values")
    if key in _MATRIX_SHAPES and mat.shape != _MATRIX_SHAPES[key]:
        raise CalibrationError(
            f"calibration file {path}: key '{key}' must be 3×3, got {mat.shape[0]}×{mat.shape[1]}"
        )
    if key in _VECTOR_SIZES and mat.size not in _VECTOR_SIZES[key]:
        raise CalibrationError(
            f"calibration file {path}: key '{key}' must have {_VECTOR_SIZES[key]} elements, "
            f"got {mat.size}"
        )
    return mat


def _read_int(fs: cv2.FileStorage, key: str, path: str) -> int:
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        raise CalibrationError(f"calibration file {path}: missing key '{key}'")
    if not (node.isInt() or node.isReal()):
        raise CalibrationError(f"calibration file {path}: key '{key}' is not a number")
    value = node.real()
    if not (np.isfinite(value) and value == int(value) and value > 0):
        raise CalibrationError(f"calibration file {path}: key '{key}' must be a positive integer")
    return int(value)


def _check_rotation(R: np.ndarray, key: str, path: str) -> None:
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CalibrationError(f"calibration file {path}: key '{key}' is not a rotation matrix")


def load_calibration(path: str | Path) -> StereoCalibration:
    """Read a calibration written by `save_calibration` (or by any OpenCV program with the same
    keys). Raises CalibrationError naming the missing or bad key."""
    p = str(path)
    if not Path(p).is_file():
        raise CalibrationError(f"calibration file {p} not found")
    if Path(p).stat().st_size == 0:
        raise CalibrationError(f"calibration file {p} is empty")
    try:
        fs = cv2.FileStorage(p, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # OpenCV 5 surfaces parse errors as SystemError
        raise CalibrationError(f"calibration file {p} is not a valid OpenCV YAML/XML file") from exc
    if not fs.isOpened():
        raise CalibrationError(f"calibration file {p} cannot be opened as OpenCV YAML/XML")
    try:
        width = _read_int(fs, "image_width", p)
        height = _read_int(fs, "image_height", p)
        m = {k: _read_matrix(fs, k, p, True) for k in ("K1", "D1", "K2", "D2", "R", "T")}
        R_BL = _read_matrix(fs, "R_BL", p, False)
        T_BL = _read_matrix(fs, "T_BL", p, False)
    finally:
        fs.release()
    for k in ("K1", "K2"):
        K = m[k]
        if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0.0, 0.0, 1.0])):
            raise CalibrationError(f"calibration file {p}: key '{k}' is not a camera matrix")
    _check_rotation(m["R"], "R", p)
    if (R_BL is None) != (T_BL is None):
        missing = "T_BL" if T_BL is None else "R_BL"
        raise CalibrationError(f"calibration file {p}: missing key '{missing}' (R_BL and T_BL "
                               "go together)")
    if R_BL is not None:
        if R_BL.shape != (3, 3):
            raise CalibrationError(f"calibration file {p}: key 'R_BL' must be 3×3")
        _check_rotation(R_BL, "R_BL", p)
        if T_BL is not None and T_BL.size != 3:
            raise CalibrationError(f"calibration file {p}: key 'T_BL' must have 3 elements")
    return StereoCalibration(
        K1=m["K1"], D1=m["D1"].ravel(), K2=m["K2"], D2=m["D2"].ravel(), R=m["R"],
        T=m["T"].reshape(3), image_size=(width, height), R_BL=R_BL,
        T_BL=None if T_BL is None else T_BL.reshape(3),
    )


# --------------------------------------------------------------------------------------------
# Calibration from chessboard views (Zhang's method, the paper's reference [22])
# --------------------------------------------------------------------------------------------


def chessboard_object_points(pattern: tuple[int, int], square_m: float) -> np.ndarray:
    """Inner-corner coordinates (cols·rows, 3) in the board frame, in the order
    cv2.findChessboardCorners returns them: row by row, `cols` corners per row."""
    cols, rows = pattern
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64) * float(square_m)
    return np.hstack([grid, np.zeros((cols * rows, 1))])


def find_chessboard(gray: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) of a chessboard in a grey (or BGR) image, or None."""
    g = gray if gray.ndim == 2 else cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(g, tuple(pattern), flags=flags)
    if not found or corners is None:
        return None
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    corners = cv2.cornerSubPix(g, corners.astype(np.float32), (5, 5), (-1, -1), crit)
    return corners.reshape(-1, 2).astype(np.float64)


def calibrate_stereo(
    pairs: list[tuple[np.ndarray, np.ndarray]],
    pattern: tuple[int, int],
    square_m: float,
    flags: int = cv2.CALIB_FIX_K3,
    R_BL: np.ndarray | None = None,
    T_BL: np.ndarray | None = None,
    min_views: int = 3,
) -> tuple[StereoCalibration, float]:
    """Stereo calibration from chessboard image pairs: (calibration, RMS reprojection error px).

    Each camera is calibrated on its own (cv2.calibrateCamera with `flags`, Zhang's method),
    then the pair with the intrinsics held (cv2.stereoCalibrate, CALIB_FIX_INTRINSIC). `pattern`
    is (cols, rows) of *inner* corners; `square_m` the square size, which sets the unit of T.
    Pairs where either view misses the board are skipped; fewer than `min_views` usable pairs
    is a CalibrationError. The mount (R_BL, T_BL) cannot be seen by a chessboard; pass it to
    carry it into the result.
    """
    if square_m <= 0:
        raise CalibrationError("square size must be positive")
    if len(pattern) != 2 or min(pattern) < 2:
        raise CalibrationError(f"bad chessboard pattern {pattern}: (cols, rows) inner corners")
    obj = chessboard_object_points(pattern, square_m).astype(np.float32)
    obj_pts, pts_l, pts_r = [], [], []
    size: tuple[int, int] | None = None
    for left, right in pairs:
        if left.shape[:2] != right.shape[:2]:
            raise CalibrationError("left and right images of a pair differ in size")
        s = (int(left.shape[1]), int(left.shape[0]))
        if size is None:
            size = s
        elif s != size:
            raise CalibrationError("calibration images differ in size")
        cl = find_chessboard(left, pattern)
        cr = find_chessboard(right, pattern)
        if cl is None or cr is None:
            continue
        # The same corner must come first in both views (a board can be found "backwards").
        if np.dot(cl[-1] - cl[0], cr[-1] - cr[0]) < 0:
            cr = cr[::-1].copy()
        obj_pts.append(obj)
        pts_l.append(cl.astype(np.float32).reshape(-1, 1, 2))
        pts_r.append(cr.astype(np.float32).reshape(-1, 1, 2))
    if size is None or len(obj_pts) < min_views:
        raise CalibrationError(
            f"chessboard {pattern[0]}x{pattern[1]} found in both images of only "
            f"{len(obj_pts)} pair(s); at least {min_views} are needed"
        )
    _, K1, D1, _, _ = cv2.calibrateCamera(obj_pts, pts_l, size, None, None, flags=flags)
    _, K2, D2, _, _ = cv2.calibrateCamera(obj_pts, pts_r, size, None, None, flags=flags)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        obj_pts, pts_l, pts_r, K1, D1, K2, D2, size, flags=cv2.CALIB_FIX_INTRINSIC,
        criteria=crit,
    )
    calib = StereoCalibration(
        K1=np.asarray(K1, float), D1=np.asarray(D1, float).ravel(), K2=np.asarray(K2, float),
        D2=np.asarray(D2, float).ravel(), R=np.asarray(R, float),
        T=np.asarray(T, float).reshape(3), image_size=size,
        R_BL=None if R_BL is None else np.asarray(R_BL, float),
        T_BL=None if T_BL is None else np.asarray(T_BL, float).reshape(3),
    )
    return calib, float(rms)
