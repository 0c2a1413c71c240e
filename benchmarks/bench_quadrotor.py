"""Seed 002's library parts: cost of the plant step, the EKF and a closed-loop second.

    .venv/bin/python benchmarks/bench_quadrotor.py [--repeats 5]

Prints the median over `--repeats` runs of: one plant step (midpoint rule, 1 kHz, airborne), one EKF
output period (N = 5 sub-steps), one pixel update (numerical Jacobian + filterpy), and the wall
time of one simulated second of tools/quadrotor_harness (plant 1 kHz, IMU/EKF/control 200 Hz,
altimeter and camera 20 Hz), with the machine it ran on.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from benchmarks.machine import describe  # noqa: E402
from firmware_sim.estimation.quadrotor_ekf import QuadrotorEKF, QuadrotorEkfParams  # noqa: E402
from firmware_sim.vehicle.ground_robot import circle  # noqa: E402
from firmware_sim.vehicle.quadrotor import Quadrotor  # noqa: E402
from firmware_sim.vehicle.quadrotor_params import hummingbird  # noqa: E402
from tools.quadrotor_harness import HarnessConfig, run  # noqa: E402


def _median_us(fn, n: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(describe())
    p = hummingbird()
    plant = Quadrotor(p, 1000)
    steps = []
    for _ in range(args.repeats):  # 5 s of a slow tumble, airborne throughout
        plant.reset(0, (0.0, 0.0, -500.0), rates=(0.1, -0.1, 0.05))
        plant.set_motor_commands((p.hover_delta * 1.001, p.hover_delta, p.hover_delta,
                                  p.hover_delta))
        steps.append(_median_us(plant.step, 5000, 1))
    print(f"plant step            {statistics.median(steps):8.2f} µs")
    x0 = np.array([0.1, -0.1, -6.0, 0.2, 0.1, 0.0, 0.01, -0.02, 0.1])
    ekf = QuadrotorEKF(QuadrotorEkfParams(), x0, np.eye(9) * 0.01)
    print(f"EKF propagate (N = 5) {_median_us(lambda: ekf.propagate(0.005, (0.01, 0.02, 0.03), -9.8, 1.0, 0.2), 500, args.repeats):8.2f} µs")  # noqa: E501
    print(f"EKF pixel update      {_median_us(lambda: ekf.update_pixels(5.0, -3.0), 500, args.repeats):8.2f} µs")  # noqa: E501
    walls = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run(HarnessConfig(), 5.0, seed=1, robot=circle(1.0, 5.0))
        walls.append((time.perf_counter() - t0) / 5.0)
    w = statistics.median(walls)
    print(f"harness, 1 s simulated {w * 1e3:7.1f} ms wall ({1 / w:.1f}× real time)")


if __name__ == "__main__":
    main()
