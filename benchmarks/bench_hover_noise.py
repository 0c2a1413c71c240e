"""The paper hover through the default vision path against vertex noise (issue 11's table).

    .venv/bin/python benchmarks/bench_hover_noise.py [--seeds 7,8] [--duration 30]

For vertex noise σ ∈ {0, 0.25, 0.5, 1} px (`camera.pixel_noise_px`, default image noise) and
each seed: 30 s in-process hovers on the defaults (the paper's measurement — the target centre
in the body frame, MCU2 applying MCU1's attitude at the exposure — and the default [plant]
tolerances); prints rms_xy, rms_z, max tilt, the located share, the fix error against truth
(position MCU2 flew on) and MCU1's largest attitude-estimate error, against the acceptance
bounds (rms_xy, rms_z ≤ 30 mm and tilt ≤ 5° up to 0.5 px; ≤ 50 mm and ≤ 8° at 1 px).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="7,8")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--sigmas", default="0,0.25,0.5,1")
    args = ap.parse_args()
    from benchmarks.flights import fly
    from benchmarks.machine import describe

    seeds = [int(s) for s in args.seeds.split(",")]
    sigmas = [float(s) for s in args.sigmas.split(",")]
    cases = [(f"{sig}px", seed, [f"camera.pixel_noise_px={sig}"])
             for sig in sigmas for seed in seeds]
    rows = fly(cases, args.duration, label="hovers")
    print(f"machine: {describe()}")
    print(f"{'sigma_px':>8} {'seed':>4} {'rms_xy_mm':>9} {'rms_z_mm':>8} {'tilt_deg':>8} "
          f"{'located':>8} {'fix_err_mm':>10} {'att_max_deg':>11} {'bounds':>7}")
    for (name, seed, _), r in zip(cases, rows, strict=True):
        sig = float(name[:-2])
        xy, tilt = (0.05, 8.0) if sig > 0.5 else (0.03, 5.0)
        ok = (not r["crashed"] and r["rms_xy_m"] <= xy and r["rms_z_m"] <= xy
              and r["max_tilt_deg"] <= tilt and r["vision_located_fraction"] == 1.0)
        print(f"{sig:8.2f} {seed:4d} {r['rms_xy_m'] * 1e3:9.1f} {r['rms_z_m'] * 1e3:8.1f} "
              f"{r['max_tilt_deg']:8.2f} {r['vision_located_fraction']:8.1%} "
              f"{(r['vision_rms_error_m'] or float('nan')) * 1e3:10.1f} "
              f"{r['attitude_error_max_deg'] or float('nan'):11.3f} "
              f"{'met' if ok else 'MISSED':>7}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
