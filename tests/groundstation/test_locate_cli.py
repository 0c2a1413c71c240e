"""`groundstation locate` / `calibrate` end to end, and the ground station's frame sources."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from firmware_sim.vehicle.chessboard import Chessboard, render_chessboard_pair
from firmware_sim.vehicle.scene import TargetScene
from firmware_sim.vehicle.stereo_rig import R_BODY_CAMERA_DEFAULT, StereoRig
from groundstation.cli import main
from groundstation.frame_source import (
    CallableFrameSource,
    CameraFrame,
    CameraFrameSource,
    FileFrameSource,
    FrameSourceError,
)
from groundstation.vision.calibration import load_calibration, save_calibration
from protocol.frames import euler_zyx_to_R

HOVER = np.array([0.0, 1.40, 0.60])
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A project-rendered pair at the hover point and the rig's calibration file."""
    d = tmp_path_factory.mktemp("sample")
    rig = StereoRig.paper_default()
    left, right = rig.render_pair(np.eye(3), HOVER, np.random.default_rng(1))
    cv2.imwrite(str(d / "left.png"), left)
    cv2.imwrite(str(d / "right.png"), right)
    save_calibration(d / "calibration.yaml", rig.calibration())
    return d


def run_locate(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["locate", *args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def paths(d: Path, left: str = "left.png", right: str = "right.png",
          cal: str = "calibration.yaml") -> list[str]:
    return ["--left", str(d / left), "--right", str(d / right), "--calibration", str(d / cal)]


def test_locate_project_rendered_pair_via_subprocess(sample: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "groundstation.cli", "locate", *paths(sample)],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1  # one JSON object
    fix = json.loads(lines[0])
    np.testing.assert_allclose(fix["position_m"], HOVER, atol=0.01)
    assert abs(fix["yaw_deg"]) < 0.5
    # The paper's measurement: the centre 1.40 m behind the level aircraft (body −y).
    np.testing.assert_allclose(fix["target_body_m"], [0.0, -1.40, 0.0], atol=0.005)
    assert fix["centre_pairs"] == 4 and "position_from_centre_m" not in fix
    assert fix["inliers"] == 8
    assert np.array(fix["points_m"]).shape == (8, 3)
    np.testing.assert_allclose(fix["points_m"], TargetScene().vertices_world(), atol=0.01)
    assert fix["reprojection_error_px"] < 0.05
    assert fix["time_ms"] > 0


def test_locate_perturbed_pose_and_target_file(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    rig = StereoRig.paper_default()
    pose = HOVER + np.array([0.04, -0.1, 0.03])
    left, right = rig.render_pair(euler_zyx_to_R(0.1, 0.0, 0.0), pose, np.random.default_rng(0))
    cv2.imwrite(str(tmp_path / "left.png"), left)
    cv2.imwrite(str(tmp_path / "right.png"), right)
    save_calibration(tmp_path / "calibration.yaml", rig.calibration())
    code, out, _ = run_locate(capsys, *paths(tmp_path))
    assert code == 0
    fix = json.loads(out)
    np.testing.assert_allclose(fix["position_m"], pose, atol=0.01)
    assert fix["yaw_deg"] == pytest.approx(np.degrees(0.1), abs=0.5)
    # With the attitude at the exposure (as the IMU would give it) the centre gives the
    # position too — the paper's method, far better than the 6-DoF fit laterally.
    code, out, _ = run_locate(capsys, *paths(tmp_path), "--attitude",
                              f"{np.degrees(0.1)},0,0")
    both = json.loads(out)
    np.testing.assert_allclose(both["position_from_centre_m"], pose, atol=0.003)
    assert both["attitude_deg"] == pytest.approx([np.degrees(0.1), 0.0, 0.0])
    code, _, err = run_locate(capsys, *paths(tmp_path), "--attitude", "5,nan,0")
    assert code == 2 and "attitude" in err
    # Tell the ground station the board stands 0.1 m further along x: the fix moves with it.
    (tmp_path / "t.toml").write_text("[target]\ncentre_m = [0.1, 0.0, 0.60]\n")
    code, out, _ = run_locate(capsys, *paths(tmp_path), "--target", str(tmp_path / "t.toml"))
    assert code == 0
    np.testing.assert_allclose(json.loads(out)["position_m"], pose + [0.1, 0, 0], atol=0.01)


def draw_with_plain_opencv(camera_centre: np.ndarray) -> np.ndarray:
    """The target as one camera at `camera_centre` (looking along −y) sees it, drawn with
    cv2.projectPoints + cv2.fillPoly only — no project code."""
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    R_cw = np.array([[-1.0, 0, 0], [0, 0, -1], [0, -1, 0]])
    rvec, tvec = cv2.Rodrigues(R_cw)[0], -R_cw @ camera_centre
    a, b = 0.20, 0.15
    outer = np.array([[a, 0, 0.6 + b], [-a, 0, 0.6 + b], [-a, 0, 0.6 - b], [a, 0, 0.6 - b]])
    inner = (outer - [0, 0, 0.6]) * 0.5 + [0, 0, 0.6]
    board = (outer - [0, 0, 0.6]) * 2.0 + [0, 0, 0.6]
    img = np.full((240, 320, 3), 128, np.uint8)
    for P, colour in ((board, (240, 240, 240)), (outer, (30, 30, 200)), (inner, (240, 240, 240))):
        uv, _ = cv2.projectPoints(P, rvec, tvec, K, None)
        pts = np.rint(uv.reshape(-1, 2) * 256).astype(np.int32)
        cv2.fillPoly(img, [pts], colour, cv2.LINE_AA, 8)
    return img


def test_locate_pair_drawn_with_plain_opencv(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    cv2.imwrite(str(tmp_path / "left.png"), draw_with_plain_opencv(np.array([0.06, 1.35, 0.6])))
    cv2.imwrite(str(tmp_path / "right.png"), draw_with_plain_opencv(np.array([-0.06, 1.35, 0.6])))
    save_calibration(tmp_path / "calibration.yaml", StereoRig.paper_default().calibration())
    code, out, err = run_locate(capsys, *paths(tmp_path))
    assert code == 0, err
    np.testing.assert_allclose(json.loads(out)["position_m"], HOVER, atol=0.01)


# ------------------------------------------------------------------------------------------
# Exit status 1: not found / not located
# ------------------------------------------------------------------------------------------


def test_target_missing_in_left_image(sample: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    cv2.imwrite(str(tmp_path / "grey.png"), np.full((240, 320, 3), 128, np.uint8))
    code, out, err = run_locate(capsys, "--left", str(tmp_path / "grey.png"), "--right",
                                str(sample / "right.png"), "--calibration",
                                str(sample / "calibration.yaml"))
    assert code == 1 and out == ""
    assert "left image" in err and "grey.png" in err and "no red region" in err
    assert len(err.strip().splitlines()) == 1


def test_target_partly_out_of_view_in_right_image(sample: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    rig = StereoRig.paper_default()
    _, right = rig.render_pair(euler_zyx_to_R(-0.45, 0, 0), HOVER, np.random.default_rng(0))
    cv2.imwrite(str(tmp_path / "r.png"), right)
    code, _, err = run_locate(capsys, "--left", str(sample / "left.png"), "--right",
                              str(tmp_path / "r.png"), "--calibration",
                              str(sample / "calibration.yaml"))
    assert code == 1
    assert "right image" in err and "border" in err


def test_swapped_images_are_not_located(sample: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_locate(capsys, *paths(sample, left="right.png", right="left.png"))
    assert code == 1 and "not located" in err


# ------------------------------------------------------------------------------------------
# Exit status 2: unusable input
# ------------------------------------------------------------------------------------------


def test_missing_and_corrupt_image_files(sample: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_locate(capsys, *paths(sample, left="nope.png"))
    assert code == 2 and "not found" in err and "nope.png" in err
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(200)))
    code, _, err = run_locate(capsys, "--left", str(sample / "left.png"), "--right",
                              str(tmp_path / "bad.png"), "--calibration",
                              str(sample / "calibration.yaml"))
    assert code == 2 and "bad.png" in err and "corrupt" in err
    (tmp_path / "empty.png").write_bytes(b"")
    code, _, err = run_locate(capsys, "--left", str(tmp_path / "empty.png"), "--right",
                              str(sample / "right.png"), "--calibration",
                              str(sample / "calibration.yaml"))
    assert code == 2 and "empty.png" in err


def test_mismatched_and_wrong_sizes(sample: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    cv2.imwrite(str(tmp_path / "small.png"), np.full((120, 160, 3), 128, np.uint8))
    code, _, err = run_locate(capsys, "--left", str(sample / "left.png"), "--right",
                              str(tmp_path / "small.png"), "--calibration",
                              str(sample / "calibration.yaml"))
    assert code == 2 and "sizes differ" in err
    code, _, err = run_locate(capsys, "--left", str(tmp_path / "small.png"), "--right",
                              str(tmp_path / "small.png"), "--calibration",
                              str(sample / "calibration.yaml"))
    assert code == 2 and "160×120" in err and "320×240" in err


def test_bad_calibration_files(sample: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    text = (sample / "calibration.yaml").read_text()
    (tmp_path / "nok2.yaml").write_text(text.replace("K2:", "K9:"))
    code, _, err = run_locate(capsys, "--left", str(sample / "left.png"), "--right",
                              str(sample / "right.png"), "--calibration",
                              str(tmp_path / "nok2.yaml"))
    assert code == 2 and "missing key 'K2'" in err
    code, _, err = run_locate(capsys, *paths(sample, cal="absent.yaml"))
    assert code == 2 and "not found" in err
    (tmp_path / "junk.yaml").write_text("%YAML:1.0\n{[}")
    code, _, err = run_locate(capsys, "--left", str(sample / "left.png"), "--right",
                              str(sample / "right.png"), "--calibration",
                              str(tmp_path / "junk.yaml"))
    assert code == 2 and "junk.yaml" in err


@pytest.mark.parametrize(
    "toml, words",
    [
        ("outer_width_m = 0.4\ncolour = 'red'\n", ["unknown key 'colour'"]),
        ("[target]\nspeed = 3\n", ["unknown key 'target.speed'"]),
        ("outer_width_m = 'wide'\n", ["outer_width_m"]),
        ("inner_width_m = 0.5\n", ["inner < outer"]),
        ("centre_m = [0, 0]\n", ["centre_m"]),
        ("rotation = [[2, 0, 0], [0, 0, 1], [0, 1, 0]]\n", ["rotation"]),
        ("outer_width_m = = 3\n", ["not valid TOML"]),
    ],
)
def test_bad_target_files(sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                          toml: str, words: list[str]) -> None:
    (tmp_path / "t.toml").write_text(toml)
    code, _, err = run_locate(capsys, *paths(sample), "--target", str(tmp_path / "t.toml"))
    assert code == 2
    for w in words:
        assert w in err


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["locate", "--left", "x.png"]) == 2
    assert main([]) == 2
    assert main(["calibrate", "--pairs", ".", "--pattern", "nine", "--square", "0.02",
                 "--out", "c.yaml"]) == 2
    _, err = capsys.readouterr()
    assert "Traceback" not in err and "pattern" in err


# ------------------------------------------------------------------------------------------
# calibrate
# ------------------------------------------------------------------------------------------


def test_calibrate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = StereoRig.paper_default()
    board = Chessboard(pattern=(9, 6), square_m=0.025)
    rng = np.random.default_rng(8)
    centre = np.array([4 * 0.025, 2.5 * 0.025, 0.0])
    pairs = tmp_path / "pairs"
    pairs.mkdir()
    for k in range(8):
        R = cv2.Rodrigues(rng.uniform(-0.45, 0.45, 3))[0] @ R_BODY_CAMERA_DEFAULT
        c = np.array([rng.uniform(-0.06, 0.06), -rng.uniform(0.45, 0.65), 0.0])
        left, right = render_chessboard_pair(rig, board, R, c - R @ centre)
        cv2.imwrite(str(pairs / f"left_{k}.png"), left)
        cv2.imwrite(str(pairs / f"right_{k}.png"), right)
    save_calibration(tmp_path / "mount.yaml", rig.calibration())
    out_file = tmp_path / "c.yaml"
    code = main(["calibrate", "--pairs", str(pairs), "--pattern", "9x6", "--square", "0.025",
                 "--out", str(out_file), "--mount-from", str(tmp_path / "mount.yaml")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "RMS reprojection error" in out
    rms = float(out.split("RMS reprojection error")[1].split("px")[0])
    assert rms < 0.2
    cal = load_calibration(out_file)
    assert np.linalg.norm(cal.T - [-0.12, 0, 0]) < 2e-3
    assert cal.R_BL is not None
    # Not a chessboard in sight: exit 1; no such directory: exit 2.
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"left_{k}.png"), np.full((240, 320), 128, np.uint8))
        cv2.imwrite(str(tmp_path / f"right_{k}.png"), np.full((240, 320), 128, np.uint8))
    assert main(["calibrate", "--pairs", str(tmp_path), "--pattern", "9x6", "--square",
                 "0.025", "--out", str(tmp_path / "x.yaml")]) == 1
    assert main(["calibrate", "--pairs", str(tmp_path / "none"), "--pattern", "9x6",
                 "--square", "0.025", "--out", str(tmp_path / "x.yaml")]) == 2
    _, err = capsys.readouterr()
    assert "Traceback" not in err and "only 0 pair" in err


# ------------------------------------------------------------------------------------------
# Frame sources
# ------------------------------------------------------------------------------------------


def test_file_frame_source_pairs_by_key(tmp_path: Path) -> None:
    for k in (10, 2, 1):
        img = np.full((24, 32, 3), k, np.uint8)
        cv2.imwrite(str(tmp_path / f"left_{k}.png"), img)
        cv2.imwrite(str(tmp_path / f"right_{k}.png"), img + 1)
    src = FileFrameSource.from_directory(tmp_path, period_us=55_000, start_us=1000)
    frames = list(src)
    assert len(src) == 3 and [int(f.left[0, 0, 0]) for f in frames] == [1, 2, 10]
    assert [f.exposure_us for f in frames] == [1000, 56_000, 111_000]
    assert all(int(f.right[0, 0, 0]) == int(f.left[0, 0, 0]) + 1 for f in frames)
    src.close()
    (tmp_path / "left_99.png").write_bytes((tmp_path / "left_1.png").read_bytes())
    with pytest.raises(FrameSourceError, match="99"):
        FileFrameSource.from_directory(tmp_path)


def test_file_frame_source_errors(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((10, 10, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((12, 10, 3), np.uint8))
    with pytest.raises(FrameSourceError, match="differ"):
        list(FileFrameSource([tmp_path / "a.png"], [tmp_path / "b.png"]))
    with pytest.raises(FrameSourceError, match="1 left images but 2 right"):
        FileFrameSource([tmp_path / "a.png"], [tmp_path / "a.png", tmp_path / "b.png"])
    with pytest.raises(FrameSourceError, match="not a directory"):
        FileFrameSource.from_directory(tmp_path / "a.png")
    grey = tmp_path / "g.png"
    cv2.imwrite(str(grey), np.zeros((10, 10), np.uint8))
    frame = next(iter(FileFrameSource([grey], [grey])))
    assert frame.left.shape == (10, 10, 3)  # grey files are expanded to BGR


def test_callable_frame_source() -> None:
    rig = StereoRig.paper_default()
    rng = np.random.default_rng(0)

    def simulated(k: int):
        if k == 3:
            return None
        left, right = rig.render_pair(np.eye(3), HOVER, rng)
        return (k * 55_000, left, right)

    frames = list(CallableFrameSource(simulated))
    assert [f.exposure_us for f in frames] == [0, 55_000, 110_000]
    assert all(isinstance(f, CameraFrame) and f.left.shape == (240, 320, 3) for f in frames)
    blank = np.zeros((2, 2, 3), np.uint8)
    src = CallableFrameSource(lambda k: CameraFrame(k, (blank, blank)), count=5)
    assert [f.exposure_us for f in src] == [0, 1, 2, 3, 4]


def test_camera_frame_source_reports_missing_cameras() -> None:
    with pytest.raises(FrameSourceError, match="cannot open camera 97"):
        CameraFrameSource(indices=(97, 98))


def test_file_frame_source_reads_a_record_frames_recording(tmp_path: Path) -> None:
    """The layout `sitl run --record-frames` writes (groundstation/frame_record.py), in
    recorded order — so a recording feeds `groundstation run --pairs` and `calibrate`."""
    from groundstation.frame_record import frame_names

    for index, exposure in ((2, 110_000), (0, 0), (1, 55_000)):
        img = np.full((24, 32, 3), index, np.uint8)
        left, right = frame_names(index, exposure)
        cv2.imwrite(str(tmp_path / left), img)
        cv2.imwrite(str(tmp_path / right), img + 10)
    frames = list(FileFrameSource.from_directory(tmp_path))
    assert [int(f.left[0, 0, 0]) for f in frames] == [0, 1, 2]
    assert all(int(f.right[0, 0, 0]) == int(f.left[0, 0, 0]) + 10 for f in frames)


def test_camera_frame_source_reads_two_video_files(tmp_path: Path) -> None:
    """Video files open like cameras (cv2.VideoCapture); with end_at_eof the last frame
    ends the iteration instead of an error."""
    paths = [tmp_path / "l.avi", tmp_path / "r.avi"]
    writers = [cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"FFV1"), 18.0, (32, 24))
               for p in paths]
    for k in range(4):
        for i, w in enumerate(writers):
            w.write(np.full((24, 32, 3), 10 * k + i, np.uint8))
    for w in writers:
        w.release()
    clock = iter(range(0, 10_000, 100))
    src = CameraFrameSource((str(paths[0]), str(paths[1])), clock_us=lambda: next(clock),
                            end_at_eof=True)
    frames = list(src)
    src.close()
    assert [int(f.left[0, 0, 0]) for f in frames] == [0, 10, 20, 30]  # lossless FFV1
    assert [int(f.right[0, 0, 0]) for f in frames] == [1, 11, 21, 31]
    assert [f.exposure_us for f in frames] == [0, 100, 200, 300]  # stamped at each grab
