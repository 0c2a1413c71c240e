"""`sitl report DIR [--plots]` on a real session directory."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from tools.config import load_config
from tools.session import InProcessSession

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report")
    InProcessSession(load_config(overrides=["session.duration_s=6"]), out).run()
    return out


def test_report_prints_the_tables(session_dir):
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "report", str(session_dir)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={"COLUMNS": "200", "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    for word in ("attitude_loop", "lateral_loop", "modem_up", "capture_usb", "total", "mcu1",
                 "modem queues", "up position_fix", "up gcs", "down telemetry",
                 "down replies"):
        assert word in r.stdout, word


def test_status_view_shows_the_modem_load() -> None:
    from rich.console import Console

    from groundstation.status_view import render

    status = {"wall_s": 3.0, "frames": 50, "located": 50,
              "modem": {"up": 0.156, "down": 0.12, "queued": {"position_fix": 0, "gcs": 4},
                        "dropped": 7}}
    con = Console(width=200, record=True)
    con.print(render(status, "realtime", 10.0, signing=True))
    text = con.export_text()
    assert "modem load" in text and "up  16 %" in text and "gcs 4" in text \
        and "dropped 7" in text


def test_plots_are_written_and_non_empty(session_dir):
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "report", str(session_dir),
                        "--plots"], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    for name in ("release_error.png", "link_latency.png", "latency_decomposition.png",
                 "flight_attitude.png", "flight_position.png", "flight_velocity.png",
                 "flight_lateral_control.png", "flight_altitude.png", "flight_pwm.png"):
        p = session_dir / name
        assert p.exists() and p.stat().st_size > 5000, name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = cv2.imread(str(p))  # a PNG that decodes, of a size readable at a glance
        assert img is not None, name
        h, w = img.shape[:2]
        assert 600 <= w <= 2000 and 250 <= h <= 1600, (name, w, h)
        assert float(img.std()) > 5.0, name  # not blank


@pytest.fixture(scope="module", params=["lockstep", "realtime"])
def two_process_dir(request, tmp_path_factory) -> Path:
    """What `sitl run --mode lockstep|realtime` writes (its timing.json has a ground_pc
    clock entry of another shape than the MCUs')."""
    out = tmp_path_factory.mktemp(request.param)
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", request.param,
                        "--duration", "2.5", "--out", str(out), "--no-status", "--gcs", ""],
                       cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    return out


def test_report_with_plots_works_on_two_process_sessions(two_process_dir):
    """Every mode's directory reports, with --plots, and the tables are not cut at 80
    columns when piped."""
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "report", str(two_process_dir),
                        "--plots"], cwd=ROOT, capture_output=True, text=True, timeout=180,
                       env={"PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    assert "ground_pc" in r.stdout and "lateral_loop" in r.stdout
    assert "exec mean µs" in r.stdout  # a column name cut at 80 columns reads "exec…"
    assert max(len(line) for line in r.stdout.splitlines()) > 80
    for name in ("release_error.png", "flight_position.png", "flight_pwm.png"):
        assert (two_process_dir / name).stat().st_size > 5000, name


def test_report_on_a_non_session_directory_exits_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "report", str(tmp_path)],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "not a session directory" in r.stderr
