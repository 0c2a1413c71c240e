"""A rerun into an existing session directory starts clean — and touches nothing else."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tools.session_dir import SESSION_FILES, clear_session_dir

ROOT = Path(__file__).resolve().parents[2]


def test_clearing_removes_what_a_session_writes_and_nothing_else(tmp_path):
    for name in SESSION_FILES:
        (tmp_path / name).write_text("old")
    (tmp_path / "groundstation-2.log").write_text("old")
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "meta.json").write_text("{}")
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "pictures").mkdir()  # a frames-like directory that is not ours stays
    (tmp_path / "pictures" / "a.png").write_text("mine")
    removed = clear_session_dir(tmp_path)
    assert set(removed) >= set(SESSION_FILES) | {"frames/", "groundstation-2.log"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "pictures"]
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "x.png").write_text("not a recording")
    clear_session_dir(tmp_path)
    assert (tmp_path / "frames" / "x.png").exists()


def test_a_rerun_leaves_no_stale_file_of_the_previous_one(tmp_path):
    """A stale status.json would open the live view on the last run's final screen."""
    for stale in ("status.json", "groundstation.json", "flight_pwm.png"):
        (tmp_path / stale).write_text(json.dumps({"wall_s": 31.7}))
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "run", "--duration", "1",
                        "--set", 'session.position_source="ideal"', "--out", str(tmp_path)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for stale in ("status.json", "groundstation.json", "flight_pwm.png"):
        assert not (tmp_path / stale).exists(), stale
    assert json.loads((tmp_path / "summary.json").read_text())["ended"] == "completed"
    assert "written: " in r.stdout and "modem.tlog" in r.stdout  # every file, by name
