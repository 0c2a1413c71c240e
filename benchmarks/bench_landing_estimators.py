"""Seed 003's chapter-4 bench: planar homography / differential algorithms against the 8-point.

    .venv/bin/python benchmarks/bench_landing_estimators.py [--seed 0] [--trials 50]
        [--out docs/figures/seed003] [--no-cost] [--no-plots] [--cost-repeats 200]
        [--table FILE] [--cpu N]

50 random points in a 60° field of view, depths 100–400 focal lengths (the planar algorithms on
the fronto-parallel plane at 250), 50 trials per plotted point, Gaussian noise on the
correspondences and the image velocities. Prints (and plots into --out) the mean errors of R,
p/d, n, ω and v/d against noise, depth and motion axis for the planar algorithms and the
8-point baselines (OpenCV's FM_8POINT + recoverPose for the discrete case, the continuous
8-point algorithm for the differential one), which of them wins where, and the cost of one
estimate against the number of points with a linear fit (§3.3: O(m)), and the planar errors
against their Cramér–Rao bound (`tools/landing_bounds.py`). Setting and choices:
`tools/landing_bench.py`; derivations and figures: `docs/seed003_landing.md`.

"One core": the process pins itself to one CPU (`--cpu`, default the last) and sets one BLAS
thread before numpy and OpenCV start their thread pools, so the timings are single-threaded.
Each point count is timed in several interleaved rounds (median per round, then the median of
the rounds), so a burst of load from other jobs hits all counts alike.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe, pin_to_one_cpu  # noqa: E402


def _single_threaded() -> None:
    """One BLAS/OpenMP thread: pinned to one CPU, OpenBLAS's extra thread would only compete
    with the first (it doubled the 1024-point SVD). Must run before numpy is imported."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")



def _positive_int(s: str) -> int:
    v = int(s)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {v}")
    return v


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    ap.add_argument("--trials", type=_positive_int, default=50, help="trials per point (50)")
    ap.add_argument("--out", default="docs/figures/seed003", help="directory for the PNG plots")
    ap.add_argument("--no-cost", action="store_true", help="skip the cost-vs-points sweep")
    ap.add_argument("--no-plots", action="store_true", help="print the tables only")
    ap.add_argument("--cost-repeats", type=_positive_int, default=200,
                    help="timed calls per point count (median; default 200)")
    ap.add_argument("--table", default=None, help="also write the Markdown tables to this file")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last)")
    args = ap.parse_args(argv)
    _single_threaded()
    cpu = pin_to_one_cpu(args.cpu)

    from tools.landing_bench import (
        GENERIC_T,
        GENERIC_W,
        BenchConfig,
        linear_fit,
        markdown_tables,
        run_bench,
        verdict_text,
        write_plots,
    )
    from tools.landing_bounds import planar_bounds

    cfg = replace(BenchConfig(), seed=args.seed, trials=args.trials,
                  cost_points=(8, 16, 25, 32, 64, 128, 256, 512, 1024),
                  cost_repeats=args.cost_repeats)
    print(f"machine: {describe()}; pinned to CPU {cpu}")
    print(f"seed {cfg.seed}, {cfg.n_points} points, {cfg.trials} trials per point, "
          f"f = {cfg.f_px:.1f} px, T = {cfg.translation:g} f, rotation {cfg.rotation_deg:g}°")
    res = run_bench(cfg, with_cost=not args.no_cost)
    tables = markdown_tables(res)
    print(tables)
    bound_rows = ["", "Planar estimators against the Cramér–Rao bound (noise sweep, generic "
                  "motion; tools/landing_bounds.py):", "",
                  "| σ px | R° bench | R° bound | T° bench | T° bound | ω% bench | ω% bound "
                  "| V° bench | V° bound |", "|---|---|---|---|---|---|---|---|---|"]
    for row in res.noise:
        b = planar_bounds(cfg, GENERIC_T, GENERIC_W, row["sigma_px"], draws=10, seed=cfg.seed)
        bound_rows.append(f"| {row['sigma_px']:g} | " + " | ".join(
            f"{row[k]:.3g} | {b[k]:.3g}" for k in ("planar_R_deg", "planar_T_deg",
                                                  "dplanar_w_pct", "dplanar_V_deg")) + " |")
    tables += "\n".join(bound_rows)
    print("\n".join(bound_rows))
    print()
    print("Where the planar algorithm beats the 8-point algorithm:")
    print(verdict_text(res))
    if res.cost:
        ms = [r["m"] for r in res.cost]
        for key, lab in (("planar_us", "discrete planar"), ("dplanar_us", "differential planar"),
                         ("both_planar_us", "both planar"), ("eight_us", "OpenCV 8-point"),
                         ("deight_us", "continuous 8-point")):
            a, b, r2 = linear_fit(ms, [r[key] for r in res.cost])
            print(f"cost {lab}: {a:.1f} µs + {b:.3f} µs/point (R² = {r2:.4f})")
        r25 = next(r for r in res.cost if r["m"] == 25)
        print(f"25 points, discrete + differential planar: {r25['both_planar_us']:.0f} µs "
              f"= {1e6 / r25['both_planar_us']:.0f} Hz (seed: > 150 Hz on a 450 MHz Pentium II)")
    if not args.no_plots:
        paths = write_plots(res, args.out)
        print("plots: " + ", ".join(paths))
    if args.table:
        Path(args.table).write_text(tables + "\n\nWhere planar wins:\n\n" + verdict_text(res)
                                    + "\n", encoding="utf-8")
        print(f"tables: {args.table}")
    print(f"machine at the end: {describe()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
