"""Frame recording (`sitl run --record-frames`) and `groundstation replay`.

The point of a recording is that replaying it with the station's settings reproduces the
station's estimates bit for bit; these tests check that in-process and in lockstep, that the
comparison can fail (other settings), and that bad input gives exit 2 without a traceback.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation import cli as gs_cli
from groundstation.frame_record import FrameRecorder, RecordingError, load_recording
from groundstation.replay import replay_session
from tools import sitl_cli
from tools.config import load_config
from tools.session import InProcessSession
from tools.two_process import run_two_process

ROOT = Path(__file__).resolve().parents[2]
ARGS = ["session.seed=7", "session.duration_s=3"]
PAIRS = 55  # 3 s at one exposure per 55 ms, the first at t = 0


def _record(out: Path, extra: list[str] | None = None) -> dict:
    cfg = load_config(overrides=ARGS + (extra or []))
    return InProcessSession(cfg, out, record_frames=True).run()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("recorded")
    return _record(out), out


def test_recording_holds_every_pair_the_station_received(recorded):
    summary, out = recorded
    rec = load_recording(out / "frames")
    assert len(rec.frames) == PAIRS == summary["vision"]["frames"]
    assert rec.meta["complete"] and rec.meta["pairs"] == PAIRS
    assert sum(f.position_m is not None for f in rec.frames) == summary["vision"]["located"]
    assert [f.exposure_us for f in rec.frames] == [55_000 * k for k in range(PAIRS)]
    left, right = rec.read_pair(rec.frames[3])
    assert left.shape == right.shape == (240, 320, 3)
    assert (out / "frames" / "000003_165000_L.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "calibration.yaml").is_file()
    per_pair = rec.meta["bytes"] / PAIRS
    assert 50_000 < per_pair < 300_000  # lossless, noisy 320x240 pairs: ≈ 0.2 MB


def test_replay_reproduces_the_recorded_estimates_exactly(recorded):
    _, out = recorded
    r = replay_session(out)
    assert r.frames == PAIRS and r.located() == r.located("recorded") >= PAIRS - 1
    assert r.located_differently() == 0
    assert r.max_diff_m("recorded") == (0.0, r.located())
    d, n = r.max_diff_m("received")  # what MCU2 got, after float32 and the modem
    assert d == 0.0 and n >= PAIRS - 2
    rms = r.rms_error_m()
    assert rms is not None and max(rms) < 0.01, rms
    assert all(row.truth is not None for row in r.rows)


def test_other_settings_change_the_replay(recorded):
    _, out = recorded
    r = replay_session(out, inlier_threshold_px=0.01)  # below the detector's own error
    assert 0 < r.located() < r.located("recorded")
    assert r.located_differently() > 0 and r.max_diff_m("recorded")[0] > 0.0


def test_replay_with_the_attitude_prior_is_exact(tmp_path):
    _record(tmp_path, ["vision.use_attitude_prior=true"])
    rec = load_recording(tmp_path / "frames")
    assert sum(f.attitude_prior is not None for f in rec.frames) > PAIRS // 2
    r = replay_session(tmp_path)
    assert r.located_differently() == 0 and r.max_diff_m("recorded")[0] == 0.0


def test_lockstep_records_the_same_frames_as_inprocess(recorded, tmp_path):
    _, inproc = recorded
    run_two_process("lockstep", tmp_path, None, ARGS, gcs="",
                    station_args=["--record-frames", str(tmp_path / "frames")])
    a = (inproc / "frames" / "index.csv").read_bytes()
    assert (tmp_path / "frames" / "index.csv").read_bytes() == a
    for name in ("000000_0_L.png", "000054_2970000_R.png"):
        assert (tmp_path / "frames" / name).read_bytes() == \
            (inproc / "frames" / name).read_bytes()
    assert replay_session(tmp_path).max_diff_m("recorded")[0] == 0.0


def test_replay_cli_prints_the_table_and_writes_replay_csv(recorded, tmp_path):
    _, out = recorded
    dest = tmp_path / "replay.csv"
    r = subprocess.run([sys.executable, "-m", "groundstation.cli", "replay", str(out),
                        "--out", str(dest)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "max |replay − recorded| = 0 m" in r.stdout and "rms x mm" in r.stdout
    with open(dest, encoding="ascii") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == PAIRS and rows[0]["exposure_us"] == "0"
    assert abs(float(rows[5]["err_x_m"])) < 0.02


def _corrupt(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    png = dst / "frames" / "000010_550000_L.png"
    png.write_bytes(png.read_bytes()[:300])
    return dst


@pytest.mark.parametrize("case, words", [
    ("missing", "no such directory"),
    ("empty", "no frame recording"),
    ("corrupt", "corrupt or not a PNG"),
    ("no-calibration", "calibration file not found"),
])
def test_bad_input_exits_2_naming_the_problem(recorded, tmp_path, capsys, case, words):
    _, out = recorded
    if case == "missing":
        d = tmp_path / "nope"
    elif case == "empty":
        d = tmp_path
    elif case == "corrupt":
        d = _corrupt(out, tmp_path / "copy")
    else:
        d = tmp_path / "copy"
        shutil.copytree(out, d)
        (d / "calibration.yaml").unlink()
    assert gs_cli.main(["replay", str(d)]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_record_frames_needs_the_stereo_station(tmp_path, capsys):
    rc = sitl_cli.main(["run", "--duration", "0.1", "--out", str(tmp_path), "--record-frames",
                        "--set", 'session.position_source="ideal"'])
    assert rc == 2 and "--record-frames" in capsys.readouterr().err


@pytest.mark.parametrize("threaded", [True, False])
def test_a_failing_writer_is_reported(tmp_path, threaded):
    rec = FrameRecorder(tmp_path / "frames", 2.0, threaded=threaded)
    img = np.zeros((0, 0, 3), np.uint8)  # cannot be encoded as PNG
    with pytest.raises(RecordingError):
        rec.record(0, img, img, None, None, "left image: not found")
        rec.close()
