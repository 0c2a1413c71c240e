"""benchmarks/bench_pad_vision.py: bad flags are refused; a one-trial run prints every table."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(ROOT / "benchmarks" / "bench_pad_vision.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)


@pytest.mark.parametrize("flag", ["--trials", "--pad-side", "--d0"])
def test_bad_flags_exit_2_naming_the_flag(flag):
    out = _script(flag, "0")
    assert out.returncode == 2
    assert flag in out.stderr and out.stdout == ""


@pytest.mark.slow
def test_one_trial_run_prints_every_table():
    out = _script("--trials", "1", "--seed", "3")
    assert out.returncode == 0, out.stderr
    for title in ("1. pixel noise drawn", "2. pixel noise on the correspondences",
                  "3. differential algorithm", "4. cost per frame", "5. first-principles"):
        assert title in out.stdout
    # noise-free row at 2 m: found, sub-pixel, sub-degree
    row = re.search(r"^\| 2 \| 0 \| (\d+) \| \d+ \| ([\d.]+) \|", out.stdout, re.M)
    assert row and row.group(1) == "100" and float(row.group(2)) < 0.1
    assert "machine:" in out.stdout
