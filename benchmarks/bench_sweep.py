"""Sweep throughput: runs per minute of `sitl sweep` on a dask LocalCluster, for a fixed grid.

    .venv/bin/python benchmarks/bench_sweep.py [--reps 3] [--duration 10] [--workers N]
                                               [--source stereo|ideal]

The grid is fixed: modem.latency_ms ∈ {0, 100} × camera.pixel_noise_px ∈ {0, 0.05}, one seed
(4 runs), `--duration` s of flight each, with the default stereo vision path (or the IDEAL
POSITION SENSOR with `--source ideal`). One LocalCluster (worker processes, one thread each,
one per core by default) serves every repetition; its start-up and the first repetition's
imports on the workers are reported apart (the first repetition is a warm-up, not counted).
Prints the median over `--reps` of runs/min and of the simulated-to-wall speed-up of the
whole sweep, with the machine. (A diverging run still counts: it flies its whole duration.)
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from tools.sweep import local_cluster, run_sweep  # noqa: E402
from tools.sweep_grid import parse_grid  # noqa: E402

GRID = ["modem.latency_ms=0,100", "camera.pixel_noise_px=0,0.05"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--source", choices=["stereo", "ideal"], default="stereo")
    args = ap.parse_args()
    from distributed import Client

    print(f"machine: {describe()}")
    base = [f"session.position_source={args.source}"]
    axes = parse_grid(GRID)
    t0 = time.perf_counter()
    with local_cluster(args.workers) as cluster, Client(cluster) as client, \
            tempfile.TemporaryDirectory() as tmp:
        startup = time.perf_counter() - t0
        print(f"grid: {' × '.join(GRID)}, 1 seed, {args.duration:g} s each, source "
              f"{args.source}; LocalCluster of {args.workers} worker processes "
              f"(start-up {startup:.1f} s)")
        per_min, speedup = [], []
        for rep in range(args.reps + 1):
            rec = run_sweep(axes, 1, args.duration, Path(tmp) / f"rep{rep}", base,
                            client=client, progress=False, plot=False)
            rpm = rec["runs_per_minute"]
            sim = rec["runs"] * args.duration
            label = "warm-up" if rep == 0 else f"rep {rep}"
            print(f"  {label}: {rec['runs']} runs ({rec['crashed']} crashed) in "
                  f"{rec['wall_time_s']:.2f} s wall = "
                  f"{rpm:.1f} runs/min, {sim / rec['wall_time_s']:.1f}x real time overall")
            if rep:
                per_min.append(rpm)
                speedup.append(sim / rec["wall_time_s"])
    rpm = statistics.median(per_min)
    cost_30s = args.workers * 60 / rpm * 30 / args.duration  # worker-seconds per 30 s run
    print(f"throughput: median {rpm:.1f} runs/min of {args.duration:g} s ({args.source}) on "
          f"{args.workers} workers; {statistics.median(speedup):.1f}x real time; a 30 s run "
          f"costs ≈ {cost_30s:.1f} worker-seconds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
