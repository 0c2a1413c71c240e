"""How long a session takes to start, and to stop on Ctrl-C.

    .venv/bin/python benchmarks/bench_startup.py [--runs 5] [--root CHECKOUT] [--no-realtime]

In-process (`sitl run`'s default mode): each run starts `sitl run --duration 1` and measures
from the launch to the plant's first physics step (reported by a wrapper that times the first
`Aircraft.step` and then runs `tools.sitl_cli` unchanged) and to the process's exit.

Realtime: each run starts `sitl run --mode realtime` (no GCS port, no status view) and measures from
the launch to the vehicle's "session clock zero" line (the moment its clock starts: every
process imported, the station connected, the camera process ready), then sends SIGINT once
1 s has been flown and measures until `sitl` has exited and every process of the session is
gone. Prints the median and range over the runs, and the machine. `--root` runs another
checkout's `sitl` (with this interpreter's packages), e.g. to compare with an older commit.
Python's bytecode cache is on for the measured processes (PYTHONDONTWRITEBYTECODE is removed
from their environment: a user's installation compiles each module once).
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

# Runs `sitl` as its console script does, printing when the first physics step starts.
_FIRST_STEP = """
import sys, time
from firmware_sim.vehicle.dynamics import Aircraft
_step = Aircraft.step
def step(self, *a):
    if not getattr(Aircraft, "_seen", False):
        Aircraft._seen = True
        print("first physics step at host monotonic", time.monotonic_ns() // 1000, flush=True)
    return _step(self, *a)
Aircraft.step = step
from tools.sitl_cli import main
sys.exit(main(sys.argv[1:]))
"""


def _env(root: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "PYTHONPATH": str(root)}


def inprocess_run(out: Path, root: Path = ROOT) -> tuple[float, float]:
    """(launch → first physics step, launch → exit) of `sitl run --duration 1`, in s."""
    t0_us = time.monotonic_ns() // 1000
    p = subprocess.run([sys.executable, "-c", _FIRST_STEP, "run", "--duration", "1", "--out",
                        str(out), "--no-status", "--gcs", ""], cwd=root, capture_output=True,
                       text=True, env=_env(root), timeout=120)
    t_end_us = time.monotonic_ns() // 1000
    m = re.search(r"first physics step at host monotonic (\d+)", p.stdout)
    if p.returncode != 0 or m is None:
        raise RuntimeError(f"sitl run failed: {p.stderr[-500:]}")
    return (int(m.group(1)) - t0_us) / 1e6, (t_end_us - t0_us) / 1e6


def one_run(out: Path, root: Path = ROOT) -> tuple[float, float]:
    t0_us = time.monotonic_ns() // 1000
    p = subprocess.Popen([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "realtime",
                          "--duration", "600", "--out", str(out), "--no-status", "--gcs", ""],
                         cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         env=_env(root))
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
    ap.add_argument("--no-realtime", action="store_true", help="in-process runs only")
    args = ap.parse_args()
    print(describe())
    root = args.root.resolve()
    with tempfile.TemporaryDirectory() as d:  # compile the checkout once (bytecode cache)
        inprocess_run(Path(d) / "warm", root)
    firsts, ends = [], []
    for k in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            f, e = inprocess_run(Path(d) / "s", root)
        firsts.append(f)
        ends.append(e)
        print(f"run {k + 1}: first physics step {f:.2f} s, `sitl run --duration 1` "
              f"end to end {e:.2f} s", flush=True)
    print(f"inprocess start-up to the first physics step: median "
          f"{statistics.median(firsts):.2f} s (min {min(firsts):.2f}, max {max(firsts):.2f}); "
          f"`sitl run --duration 1` end to end: median {statistics.median(ends):.2f} s "
          f"(max {max(ends):.2f}) over {args.runs} runs")
    if args.no_realtime:
        print(describe())
        return 0
    starts, stops = [], []
    for k in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            s, e = one_run(Path(d) / "s", root)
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
