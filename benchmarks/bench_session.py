"""In-process session speed: real-time factor of the paper hover, and the physics step cost.

    .venv/bin/python benchmarks/bench_session.py [--runs 5] [--duration 30]

Prints the median (and spread) of the real-time factor over several 30 s ideal-sensor hover
sessions at 1 kHz physics on one core, and the cost of one plant integration step in µs.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from firmware_sim.vehicle.dynamics import Aircraft  # noqa: E402
from tools.config import load_config  # noqa: E402
from tools.session import InProcessSession  # noqa: E402


def physics_step_us(n: int = 50_000) -> float:
    cfg = load_config()
    a = Aircraft(cfg.vehicle, cfg.rotors, 1000)
    a.reset(0, (0.0, 1.4, 0.6))
    step = a.step
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args()
    print(f"machine: {describe()}")
    rtf = []
    for i in range(args.runs):
        cfg = load_config(overrides=[f"session.duration_s={args.duration}", "session.seed=7"])
        s = InProcessSession(cfg, None).run()
        rtf.append(s["real_time_factor"])
        print(f"  run {i + 1}: {s['real_time_factor']:.1f}x real time "
              f"(rms_xy {s['hover']['rms_xy_m'] * 1000:.1f} mm)")
    steps = sorted(physics_step_us() for _ in range(3))
    print(f"inprocess ideal-sensor hover, {args.duration:.0f} s at 1 kHz physics: "
          f"real-time factor median {statistics.median(rtf):.1f}x "
          f"(min {min(rtf):.1f}x, max {max(rtf):.1f}x, {args.runs} runs)")
    print(f"physics step: {steps[1]:.2f} µs (median of 3 × 50 000 steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
