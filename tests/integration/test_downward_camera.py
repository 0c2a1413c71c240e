"""A vehicle with one camera looking down, from configuration alone (issue 13's acceptance).

A user writes a TOML file with a single `[[cameras]]` table (the optical axis along body −z),
runs `sitl run --record-frames` in-process with the ideal position sensor, and reads the
recording back with `groundstation replay`: no code names this rig anywhere.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from groundstation.frame_record import load_recording
from protocol.video_link import VideoStreamDecoder, encode_frame

DOWN = """
[session]
position_source = "ideal"

[camera]
video = "on"

[[cameras]]
name = "down"
width = 160
height = 120
fx = 150.0
fy = 150.0
cx = 80.0
cy = 60.0
position_m = [0.0, 0.0, -0.05]
optical_axis = [0.0, 0.0, -1.0]
image_down = [-1.0, 0.0, 0.0]
"""


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_one_downward_camera_from_config_flies_records_and_replays(tmp_path: Path) -> None:
    cfg = tmp_path / "down.toml"
    cfg.write_text(DOWN, encoding="utf-8")
    out = tmp_path / "run"
    r = _cli("tools.sitl_cli", "run", "--mode", "inprocess", "--duration", "3", "--seed", "3",
             "--config", str(cfg), "--record-frames", "--out", str(out), cwd=Path.cwd())
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["position_source"] == "ideal"
    # it flew: the ideal sensor's fixes held it near the setpoint
    final = np.array(summary["hover"]["final_position_m"])
    assert np.linalg.norm(final - np.array(summary["setpoint_m"])) < 0.05
    # the video link carried one 160x120 image per exposure (2 bytes per pixel on USB)
    video = summary["links"]["video"]
    assert video["sent"] == 55 and video["delivered"] == 55
    assert video["bytes"] == 55 * 160 * 120 * 2

    rec = load_recording(out / "frames")
    assert rec.camera_ids == (0,)
    assert len(rec.frames) == 55
    images = rec.read_frame(rec.frames[10])
    assert len(images) == 1 and images[0].shape[:2] == (120, 160)  # BGR, as the webcams
    # the frame codec of the video link carries it: one image, camera id 0, same pixels
    dec = VideoStreamDecoder()
    exp = rec.frames[10].exposure_us
    (frame,) = dec.feed(encode_frame(10, exp, exp + 2000, images, (0,)))
    assert frame.camera_ids == (0,)
    assert np.array_equal(frame.images[0], images[0])

    rp = _cli("groundstation.cli", "replay", str(out), cwd=Path.cwd())
    assert rp.returncode == 0, rp.stderr
    assert "55 frames of 1 image(s)" in rp.stdout
    with open(out / "replay.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 55
    assert all(r["located"] == "0" and "no stereo pair" in r["reason"] for r in rows)
