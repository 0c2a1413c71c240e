"""Seed 002's quadrotor as a session: tracking figures and the in-process real-time factor.

    .venv/bin/python benchmarks/bench_quadrotor_session.py [--seeds 3] [--duration 20]

For each target path of the issue (a 5 m circle, a straight line, a 90° step turn, all at
1 m/s) and each seed: an in-process `configs/quadrotor.toml` session with the EKF in the loop;
prints the horizontal RMS error after convergence (5 s), its max, the vertical RMS, the ANEES
and the mean NIS, then the median over seeds, the real-time factor, and the same circle with
a bias-free IMU (the estimator's floor, docs/seed002_quadrotor.md) — with the machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from tools.config import load_config  # noqa: E402
from tools.session import InProcessSession  # noqa: E402

CONFIG = str(Path(__file__).resolve().parent.parent / "configs" / "quadrotor.toml")
CASES = {
    "circle": [],
    "straight": ["quadrotor.target.path=straight"],
    "step_turn": ["quadrotor.target.path=step_turn"],
    "circle, bias-free IMU": ["quadrotor.imu.gyro_bias_dps=0", "quadrotor.imu.accel_bias_m_s2=0",
                              "quadrotor.imu.gyro_scale_error=0",
                              "quadrotor.imu.accel_scale_error=0"],
}


def fly(overrides: list[str]) -> dict:
    return InProcessSession(load_config(CONFIG, overrides)).run()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=20.0)
    a = ap.parse_args()
    print(describe())
    print(f"{'case':24s} {'seed':>4s} {'rms cm':>7s} {'max cm':>7s} {'vert cm':>7s} "
          f"{'ANEES':>6s} {'NIS a/p/h':>16s} {'RTF':>5s}")
    for case, extra in CASES.items():
        rms, rtf = [], []
        for k in range(a.seeds):
            s = fly([*extra, f"session.duration_s={a.duration}", f"session.seed={7 + k}"])
            tr, e = s["tracking"], s["ekf"]
            n = e["nis_mean"]
            rms.append(tr["rms_horizontal_m"] * 100)
            rtf.append(s["real_time_factor"])
            print(f"{case:24s} {7 + k:4d} {rms[-1]:7.2f} {tr['max_horizontal_m_after'] * 100:7.2f} "
                  f"{tr['rms_vertical_m'] * 100:7.2f} {e['anees']:6.2f} "
                  f"{n['altimeter']:5.2f}/{n['pixels']:4.2f}/{n['heading']:4.2f} {rtf[-1]:5.1f}")
        print(f"{case:24s} {'med':>4s} {statistics.median(rms):7.2f} "
              f"{'':7s} {'':7s} {'':6s} {'':16s} {statistics.median(rtf):5.1f}")


if __name__ == "__main__":
    main()
