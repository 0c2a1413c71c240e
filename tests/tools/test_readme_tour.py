"""The README's "tour in under a minute", run as written, in an empty directory.

A newcomer copies these lines; each must run to completion (exit 0) in under a minute with
no traceback, and leave what the next line reads. The block is taken from README.md between
the `<!-- tour -->` markers, so the README cannot drift from what works.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PER_COMMAND_S = 60.0


def tour_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- tour -->\s*```sh\n(.*?)```\s*<!-- /tour -->", text, re.S)
    assert m, "README.md has no tour block"
    return [ln.strip() for ln in m.group(1).splitlines()
            if ln.strip() and not ln.strip().startswith("#")]


def test_the_readme_tour_runs_as_written(tmp_path):
    cmds = tour_commands()
    assert len(cmds) >= 8 and any(c.startswith("sitl report") for c in cmds)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}"
           f"{os.environ.get('PATH', '')}"}
    took = []
    for cmd in cmds:
        t0 = time.monotonic()
        r = subprocess.run(cmd, shell=True, cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=PER_COMMAND_S)
        took.append((time.monotonic() - t0, cmd))
        assert r.returncode == 0, f"{cmd}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        assert "Traceback" not in r.stdout + r.stderr, cmd
    print("\n" + "\n".join(f"{t:5.1f} s  {c}" for t, c in took))
    assert (tmp_path / "runs/tour/flight_position.png").stat().st_size > 5000
    assert (tmp_path / "runs/tour_frames/replay.csv").exists()
    assert (tmp_path / "runs/tour_station/groundstation.json").exists()
