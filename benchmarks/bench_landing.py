"""Seed 003 chapter 6: closed-loop landings at 0, 1, 2, 4 px of noise, seeds 1–3.

    .venv/bin/python benchmarks/bench_landing.py [--config configs/landing.toml]
        [--noise 0 1 2 4] [--seeds 1 2 3] [--fix-attitude ahrs|vision] [--plot FILE.png]

Each landing is `tools.landing_harness.run_landing` of the config with σ px on the
correspondences and σ px/s on the image velocities (the seed's §6.2 study). Per landing:
touchdown position error (horizontal distance from the pad's centre), vertical speed at
touchdown, whether it diverged (left 10 m, tilted past 60°, or never touched down) or came
down hard (> 0.5 m/s, the issue's limit at ≤ 1 px), the
fixes sent and used, the height of the last fix, the RMS error of the positions the vehicle
made of the fixes (against the truth at their exposures), and the CPU time of the run. Then
per noise level: median and worst over the seeds, and the issue's targets (≤ 1 px: within
0.1 m and ≤ 0.5 m/s; 4 px: no divergence). `--plot` draws the trajectories of one seed.
Accuracy figures do not depend on the machine; CPU times do (printed with its load).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.machine import describe  # noqa: E402
from firmware_sim.landing_config import load_landing_config  # noqa: E402
from tools.landing_harness import LandingResult, run_landing  # noqa: E402


def _row(px: float, seed: int, res: LandingResult, cpu_s: float) -> dict:
    err = np.linalg.norm(res.used[:, 1:4] - res.used_truth, axis=1) if len(res.used) \
        else np.array([math.nan])
    return dict(px=px, seed=seed, error_m=res.touchdown_error_m,
                speed=res.touchdown_speed_m_s, diverged=res.diverged,
                fixes=res.stats["fixes"], used=res.stats["filter_fixes"],
                gated=res.stats["filter_gated"], last_fix_h=res.stats["last_fix_height_m"],
                fix_rms=float(np.sqrt(np.mean(err ** 2))), fix_median=float(np.median(err)),
                sigma_td=res.stats["filter_sigma_touchdown_m"],
                t_td=None if res.touchdown is None else res.touchdown.t_us * 1e-6, cpu=cpu_s)


def _plot(results: dict, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for px, res in results.items():
        axes[0].plot(res.position[:, 0], res.position[:, 1], label=f"{px:g} px")
        axes[1].plot(res.t, -res.position[:, 2], label=f"{px:g} px")
        if len(res.used):
            e = np.linalg.norm(res.used[:, 1:4] - res.used_truth, axis=1)
            axes[2].semilogy(-res.used_truth[:, 2], e, ".", ms=2, label=f"{px:g} px")
    r0 = next(iter(results.values()))
    if len(r0.reference):
        axes[1].plot(r0.reference[:, 0], -r0.reference[:, 3], "k--", lw=0.8, label="reference")
    axes[0].plot([0], [0], "k+", ms=12)
    axes[0].set(xlabel="x (m, pad front)", ylabel="y (m, pad right)", title="ground track")
    axes[0].axis("equal")
    axes[1].set(xlabel="t (s)", ylabel="height (m)", title="height")
    axes[2].set(xlabel="height at exposure (m)", ylabel="|fix − truth| (m)",
                title="fix error as the vehicle used it")
    for a in axes:
        a.legend(fontsize=7)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="configs/landing.toml")
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 1.0, 2.0, 4.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--fix-attitude", choices=["ahrs", "vision"], default=None)
    ap.add_argument("--plot", default=None, help="PNG of the trajectories (first seed)")
    args = ap.parse_args(argv)
    base = load_landing_config(args.config)
    if args.fix_attitude is not None:
        base = replace(base, landing=replace(base.landing, fix_attitude=args.fix_attitude))
    print(f"# machine: {describe()}")
    print(f"# config {args.config}, fix_attitude = {base.landing.fix_attitude}, camera "
          f"{base.pad_camera.rate_hz:g} Hz, modem {base.modem.baud:g} baud")
    print("| σ px | seed | touchdown error m | vertical speed m/s | diverged | fixes sent/used "
          "(gated) | last fix h m | fix error median / RMS m | filter σ at touchdown m "
          "| touchdown s | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    first: dict = {}
    for px in args.noise:
        for seed in args.seeds:
            cfg = base.with_noise(px, seed)
            c0 = time.process_time()
            res = run_landing(cfg)
            r = _row(px, seed, res, time.process_time() - c0)
            rows.append(r)
            if seed == args.seeds[0]:
                first[px] = res
            lf = "—" if r["last_fix_h"] is None else f"{r['last_fix_h']:.2f}"
            td = "—" if r["t_td"] is None else f"{r['t_td']:.2f}"
            print(f"| {px:g} | {seed} | {r['error_m']:.3f} | {r['speed']:.3f} | "
                  f"{'yes' if r['diverged'] else 'no'} | {r['fixes']}/{r['used']} "
                  f"({r['gated']}) | {lf} | {r['fix_median']:.3f} / {r['fix_rms']:.3f} | "
                  f"{'—' if r['sigma_td'] is None else format(r['sigma_td'], '.3f')} | "
                  f"{td} | {r['cpu']:.1f} |", flush=True)
    print()
    print("| σ px | touchdown error m (median, worst) | vertical speed m/s (median, worst) "
          "| diverged | hard (> 0.5 m/s) | target | met |")
    print("|---|---|---|---|---|---|---|")
    for px in args.noise:
        rs = [r for r in rows if r["px"] == px]
        e = np.array([r["error_m"] for r in rs])
        v = np.array([r["speed"] for r in rs])
        nd = sum(r["diverged"] for r in rs)
        hard = sum(bool(r["speed"] > 0.5) for r in rs)
        if px <= 1:
            target = "≤ 0.1 m, ≤ 0.5 m/s"
            met = nd == 0 and np.all(e <= 0.1) and np.all(v <= 0.5)
        elif px >= 4:
            target = "no divergence"
            met = nd == 0
        else:
            target, met = "—", None
        print(f"| {px:g} | {np.nanmedian(e) if np.isfinite(e).any() else math.nan:.3f}, "
              f"{np.nanmax(e) if np.isfinite(e).any() else math.nan:.3f} | "
              f"{np.nanmedian(v) if np.isfinite(v).any() else math.nan:.3f}, "
              f"{np.nanmax(v) if np.isfinite(v).any() else math.nan:.3f} | {nd}/{len(rs)} | "
              f"{hard}/{len(rs)} | "
              f"{target} | {'—' if met is None else ('yes' if met else 'NO')} |")
    if args.plot:
        _plot(first, args.plot)
        print(f"\n# plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
