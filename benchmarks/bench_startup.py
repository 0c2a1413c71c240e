"""How long a realtime session takes to start, and to stop on Ctrl-C.

    .venv/bin/python benchmarks/bench_startup.py [--runs 5] [--root CHECKOUT]

Each run starts `sitl run --mode realtime` (no GCS port, no status view) and measures from
the launch to the vehicle's "session clock zero" line (the moment its clock starts: every
process imported, the station connected, the camera process ready), then sends SIGINT once
1 s has been flown and measures until `sitl` has exited and every process of the session is
gone. Prints the median and range over the runs, and the machine. `--root` runs another
checkout's `sitl` (with this interpreter's packages), e.g. to compare with an older commit.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def one_run(out: Path, root: Path = ROOT) -> tuple[float, float]:
    t0_us = time.monotonic_ns() // 1000
    p = subprocess.Popen([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "realtime",
                          "--duration", "600", "--out", str(out), "--no-status", "--gcs", ""],
                         cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         env={**os.environ, "PYTHONPATH": str(root)})
    log = out / "vehicle.log"
    zero = None
    while zero is None:
        text = log.read_text() if log.exists() else ""
        if m := re.search(r"host monotonic (\d+)", text):
            zero = int(m.group(1))
        elif p.poll() is not None:
            raise RuntimeError("sitl ended before its session started")
        time.sleep(0.02)
    while time.monotonic_ns() // 1000 < zero + 1_000_000:
        time.sleep(0.02)
    procs = psutil.Process(p.pid).children(recursive=True)
    t_sig = time.monotonic()
    p.send_signal(signal.SIGINT)
    p.wait(timeout=60)
    psutil.wait_procs(procs, timeout=30)
    return (zero - t0_us) / 1e6, time.monotonic() - t_sig


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout to run")
    args = ap.parse_args()
    print(describe())
    starts, stops = [], []
    for k in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            s, e = one_run(Path(d) / "s", args.root.resolve())
        starts.append(s)
        stops.append(e)
        print(f"run {k + 1}: start-up {s:.2f} s, stop after SIGINT {e:.2f} s", flush=True)
    print(f"realtime start-up: median {statistics.median(starts):.2f} s "
          f"(min {min(starts):.2f}, max {max(starts):.2f}); stop after SIGINT: median "
          f"{statistics.median(stops):.2f} s (max {max(stops):.2f}) over {args.runs} runs")
    print(describe())
    return 0


if __name__ == "__main__":
    sys.exit(main())
