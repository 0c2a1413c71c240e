"""MCU1's attitude estimate against truth, remedy by remedy (issue 11, docs/attitude_estimation.md).

    .venv/bin/python benchmarks/bench_attitude.py [--seeds 7,8] [--duration 30]

The accelerometer feels Rᵀ(a + g e_z), not gravity; this aircraft accelerates sideways
directly (M5–M8). Each variant flies two scenarios per seed — the paper hover (default stereo
path) and a manoeuvre (start 0.5 m / 0.5 m / 0.2 m off the setpoint, ideal sensor so the
target stays in view) — and prints summary.json's `attitude_error_deg` (rms and max over the
flight, worst axis of ψ θ φ and worst seed) and the hover figures:

- before: the filter as it was (no alignment, raw-accelerometer tilt in the magnetometer's
  de-rotation, tilt σ 0.02 rad, the |a|≈g gate at 0.5 m/s²);
- + alignment: 10 s at rest before the flight (gyro bias and attitude);
- + filter tilt for the compass;
- + expected-force gate (0.2 m/s²) and low accelerometer weight (tilt σ 0.08 rad): the default;
- + acceleration compensation: MCU2's vision-only acceleration over CAN 0x113.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

E = "mcu1.estimator."
VARIANTS = {
    "before": ["mcu1.alignment_s=0", f'{E}mag_tilt="accelerometer"', f"{E}tilt_noise_rad=0.02",
               f"{E}yaw_noise_rad=0.03", f"{E}accel_gate_m_s2=100"],
    "+ alignment": [f'{E}mag_tilt="accelerometer"', f"{E}tilt_noise_rad=0.02",
                    f"{E}yaw_noise_rad=0.03", f"{E}accel_gate_m_s2=100"],
    "+ filter tilt for the compass": [f"{E}tilt_noise_rad=0.02", f"{E}yaw_noise_rad=0.03",
                                      f"{E}accel_gate_m_s2=100"],
    "+ gate, low weight (default)": [],
    "+ acceleration compensation": [f"{E}compensate_acceleration=true"],
}
SCENARIOS = {
    "hover": [],
    "manoeuvre": ['session.position_source="ideal"', "scenario.initial_offset_m=[0.5,-0.5,-0.2]"],
}


def _fly(args: tuple[list[str], int, float]) -> dict:
    from tools.config import load_config
    from tools.session import InProcessSession

    overrides, seed, duration = args
    cfg = load_config(None, [*overrides, f"session.seed={seed}",
                             f"session.duration_s={duration}"])
    return InProcessSession(cfg, None).run()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="7,8")
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args()
    from benchmarks.machine import describe

    seeds = [int(s) for s in args.seeds.split(",")]
    jobs = [(v, sc, seed) for v in VARIANTS for sc in SCENARIOS for seed in seeds]
    with ProcessPoolExecutor() as ex:
        out = list(ex.map(_fly, [(VARIANTS[v] + SCENARIOS[sc], seed, args.duration)
                                 for v, sc, seed in jobs]))
    print(f"machine: {describe()}")
    print(f"{'variant':<32} {'scenario':<10} {'rms_deg':>8} {'max_deg':>8} "
          f"{'rms_xy_mm':>9} {'tilt_deg':>8} {'settle_s':>8}")
    for v in VARIANTS:
        for sc in SCENARIOS:
            rs = [s for (vv, ss, _), s in zip(jobs, out, strict=True) if (vv, ss) == (v, sc)]
            rms = max(ax["rms"] for s in rs for ax in s["attitude_error_deg"].values())
            mx = max(ax["max"] for s in rs for ax in s["attitude_error_deg"].values())
            xy = max(s["hover"]["rms_xy_m"] for s in rs) * 1e3
            tilt = max(s["hover"]["max_tilt_deg"] for s in rs)
            settle = [s["hover"]["settle_time_s"] for s in rs]
            st = "never" if None in settle else f"{max(settle):.2f}"
            print(f"{v:<32} {sc:<10} {rms:8.3f} {mx:8.3f} {xy:9.1f} {tilt:8.2f} {st:>8}")
    print("rms_deg / max_deg: worst axis (ψ θ φ) and worst seed of summary.json "
          "attitude_error_deg; the rest: the hover figures (worst seed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
