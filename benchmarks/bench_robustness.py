"""Robustness of the controllers' reading to a plant that is not their model (issue 11).

    .venv/bin/python benchmarks/bench_robustness.py [--airframes 40] [--duration 30]
                                                    [--tolerances 0.05,0.10]

For each tolerance t: `--airframes` seeded airframes, every [plant] parameter drawn within
±t of the nominal model (mass, inertia per axis, each rotor's thrust constant, reaction-torque
ratio and time constant, the extra-lift slope, drag per axis) and the centre of mass within
±2 mm per axis; each flies the default 30 s stereo hover (seed k also seeds the noise) under
the default "airframe" reading and under the "si_literal" one (`--readings`). Prints the
fraction within the hover bounds (rms_xy, rms_z ≤ 30 mm, tilt ≤ 5°), the fraction that
diverged (tilt > 45°, > 0.5 m away, target lost), and the worst figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--airframes", type=int, default=40)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--tolerances", default="0.05,0.10")
    ap.add_argument("--readings", default="airframe,si_literal")
    args = ap.parse_args()
    import numpy as np

    from benchmarks.flights import fly, within_hover_bounds
    from benchmarks.machine import describe

    tols = [float(t) for t in args.tolerances.split(",")]
    readings = args.readings.split(",")
    cases = [(f"{rd}-{t}", seed, [f"plant.tolerance={t}", f'control.reading="{rd}"'])
             for rd in readings for t in tols for seed in range(1, args.airframes + 1)]
    rows = fly(cases, args.duration, label="airframes")
    print(f"machine: {describe()}")
    print(f"{'reading':>10} {'tolerance':>9} {'airframes':>9} {'in_bounds':>9} "
          f"{'diverged':>8} {'worst_xy_mm':>11} {'worst_z_mm':>10} {'worst_tilt':>10}")
    for rd in readings:
        for t in tols:
            rs = [r for (n, _, _), r in zip(cases, rows, strict=True) if n == f"{rd}-{t}"]
            ok = sum(within_hover_bounds(r) for r in rs)
            div = sum(bool(r["crashed"]) for r in rs)
            fin = [r for r in rs if r["rms_xy_m"] is not None]

            def worst(k: str, scale: float = 1.0, rows=fin) -> float:
                return float(np.max([r[k] for r in rows])) * scale if rows else float("nan")

            print(f"{rd:>10} {t:9.0%} {len(rs):9d} {ok / len(rs):9.0%} {div / len(rs):8.0%} "
                  f"{worst('rms_xy_m', 1e3):11.1f} {worst('rms_z_m', 1e3):10.1f} "
                  f"{worst('max_tilt_deg'):10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
