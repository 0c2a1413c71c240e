"""Calibration files (OpenCV FileStorage YAML) and chessboard stereo calibration."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from firmware_sim.vehicle.chessboard import Chessboard, render_chessboard_pair
from firmware_sim.vehicle.stereo_rig import R_BODY_CAMERA_DEFAULT, StereoRig
from groundstation.vision.calibration import (
    CalibrationError,
    StereoCalibration,
    calibrate_stereo,
    chessboard_object_points,
    load_calibration,
    save_calibration,
)

REQUIRED = ("K1", "D1", "K2", "D2", "R", "T", "image_width", "image_height")


def sample_calibration(mount: bool = True) -> StereoCalibration:
    R = cv2.Rodrigues(np.array([0.01, -0.02, 0.003]))[0]
    return StereoCalibration(
        K1=np.array([[301.5, 0.0, 159.2], [0.0, 300.25, 121.0], [0.0, 0.0, 1.0]]),
        D1=np.array([-0.11, 0.02, 0.001, -0.0005, 0.003]),
        K2=np.array([[299.0, 0.0, 161.0], [0.0, 299.5, 118.5], [0.0, 0.0, 1.0]]),
        D2=np.array([-0.1, 0.01, 0.0, 0.0, 0.0]),
        R=R, T=np.array([-0.1201, 0.0004, -0.0012]), image_size=(320, 240),
        R_BL=R_BODY_CAMERA_DEFAULT.copy() if mount else None,
        T_BL=np.array([0.06, -0.05, 0.0]) if mount else None,
    )


def assert_same(a: StereoCalibration, b: StereoCalibration) -> None:
    for k in ("K1", "D1", "K2", "D2", "R", "T"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=0, atol=1e-12, err_msg=k)
    assert a.image_size == b.image_size
    for k in ("R_BL", "T_BL"):
        x, y = getattr(a, k), getattr(b, k)
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_allclose(x, y, atol=1e-12)


@pytest.mark.parametrize("mount", [True, False])
def test_yaml_round_trip(tmp_path: Path, mount: bool) -> None:
    cal = sample_calibration(mount)
    path = tmp_path / "stereo.yaml"
    save_calibration(path, cal)
    text = path.read_text()
    assert "%YAML" in text and "!!opencv-matrix" in text  # OpenCV's own format
    back = load_calibration(path)
    assert_same(cal, back)
    assert back.D1.shape == (5,) and back.T.shape == (3,)
    # Readable with plain OpenCV, as any cv::FileStorage program would read it.
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("K1").mat(), cal.K1)
    assert int(fs.getNode("image_width").real()) == 320
    fs.release()


def test_rig_calibration_round_trip(tmp_path: Path) -> None:
    cal = StereoRig.paper_default().calibration()
    save_calibration(tmp_path / "c.yaml", cal)
    assert_same(cal, load_calibration(tmp_path / "c.yaml"))


def _strip_key(text: str, key: str) -> str:
    """The YAML text without `key` and its (indented) block."""
    out, skip = [], False
    for line in text.splitlines():
        if line.startswith(f"{key}:"):
            skip = True
            continue
        if skip and line.startswith(" "):
            continue
        skip = False
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("key", REQUIRED)
def test_missing_key_is_named(tmp_path: Path, key: str) -> None:
    path = tmp_path / "c.yaml"
    save_calibration(path, sample_calibration())
    path.write_text(_strip_key(path.read_text(), key))
    with pytest.raises(CalibrationError, match=f"missing key '{key}'"):
        load_calibration(path)


def test_half_a_mount_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    save_calibration(path, sample_calibration())
    path.write_text(_strip_key(path.read_text(), "T_BL"))
    with pytest.raises(CalibrationError, match="T_BL"):
        load_calibration(path)


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("image_width: 320", "image_width: wide", "image_width"),
        ("image_height: 240", "image_height: -5", "image_height"),
        ("T: !!opencv-matrix\n   rows: 3", "T: !!opencv-matrix\n   rows: 2", "T"),
    ],
)
def test_bad_values_are_named(tmp_path: Path, old: str, new: str, key: str) -> None:
    path = tmp_path / "c.yaml"
    save_calibration(path, sample_calibration())
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(CalibrationError, match=key):
        load_calibration(path)


def test_not_a_rotation_and_not_a_camera_matrix(tmp_path: Path) -> None:
    bad_R = sample_calibration()
    bad_R = StereoCalibration(**{**bad_R.__dict__, "R": bad_R.R * 2.0})
    save_calibration(tmp_path / "r.yaml", bad_R)
    with pytest.raises(CalibrationError, match="'R' is not a rotation"):
        load_calibration(tmp_path / "r.yaml")
    bad_K = sample_calibration()
    K = bad_K.K2.copy()
    K[2, 2] = 0.0
    save_calibration(tmp_path / "k.yaml", StereoCalibration(**{**bad_K.__dict__, "K2": K}))
    with pytest.raises(CalibrationError, match="'K2'"):
        load_calibration(tmp_path / "k.yaml")


@pytest.mark.parametrize("content", ["", "not: [yaml", "\x00\x01\x02\x03 binary junk"])
def test_corrupt_files(tmp_path: Path, content: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(content)
    with pytest.raises(CalibrationError):
        load_calibration(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "nope.yaml")
    assert issubclass(CalibrationError, ValueError)


def test_object_points_follow_findchessboardcorners_order() -> None:
    obj = chessboard_object_points((4, 3), 0.1)
    assert obj.shape == (12, 3)
    np.testing.assert_allclose(obj[:5], [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0],
                                         [0, 0.1, 0]])


# ------------------------------------------------------------------------------------------
# Chessboard calibration on rendered views
# ------------------------------------------------------------------------------------------


def chessboard_views(rig: StereoRig, board: Chessboard, n: int, seed: int):
    """n board poses 0.45–0.70 m in front of the rig, tilted up to ~26° about random axes."""
    rng = np.random.default_rng(seed)
    cols, rows = board.pattern
    centre = np.array([(cols - 1) * board.square_m / 2, (rows - 1) * board.square_m / 2, 0.0])
    pairs = []
    for _ in range(n):
        R = cv2.Rodrigues(rng.uniform(-0.45, 0.45, 3))[0] @ R_BODY_CAMERA_DEFAULT
        c = np.array([rng.uniform(-0.08, 0.08), -rng.uniform(0.45, 0.70),
                      rng.uniform(-0.05, 0.05)])
        pairs.append(render_chessboard_pair(rig, board, R, c - R @ centre))
    return pairs


@pytest.fixture(scope="module")
def board_pairs():
    rig = StereoRig.paper_default()
    board = Chessboard(pattern=(9, 6), square_m=0.025)
    return rig, board, chessboard_views(rig, board, 12, seed=3)


def test_calibrate_stereo_recovers_the_rig(board_pairs) -> None:
    rig, board, pairs = board_pairs
    truth = rig.calibration()
    R_BL, T_BL = truth.R_BL, truth.T_BL
    cal, rms = calibrate_stereo(pairs, board.pattern, board.square_m, R_BL=R_BL, T_BL=T_BL)
    assert rms < 0.15
    assert np.linalg.norm(cal.T - truth.T) < 1.5e-3  # within ~1 mm
    assert abs(np.linalg.norm(cal.T) - 0.12) < 1e-3  # the baseline itself
    angle = np.linalg.norm(cv2.Rodrigues(cal.R @ truth.R.T)[0])
    assert angle < 2e-3  # rad
    np.testing.assert_allclose(cal.K1, truth.K1, atol=1.0)
    np.testing.assert_allclose(cal.K2, truth.K2, atol=1.0)
    assert cal.image_size == (320, 240)
    np.testing.assert_allclose(cal.R_BL, R_BL)


def test_calibrate_stereo_needs_enough_views(board_pairs) -> None:
    _, board, pairs = board_pairs
    blank = np.full((240, 320), 128, np.uint8)
    with pytest.raises(CalibrationError, match="only 2 pair"):
        calibrate_stereo(pairs[:2] + [(blank, blank)], board.pattern, board.square_m)
    with pytest.raises(CalibrationError, match="square"):
        calibrate_stereo(pairs, board.pattern, 0.0)
