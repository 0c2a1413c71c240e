"""Sweep throughput: runs per minute of `sitl sweep` on a dask LocalCluster, for a fixed grid.

    .venv/bin/python benchmarks/bench_sweep.py [--reps 3] [--duration 10] [--workers N]
                                               [--source stereo|ideal]
    .venv/bin/python benchmarks/bench_sweep.py --demo [--reps 2] [--duration 30]
                                               [--compare OTHER_CHECKOUT]

The grid is fixed: modem.latency_ms ∈ {0, 100} × camera.pixel_noise_px ∈ {0, 0.05}, one seed
(4 runs), `--duration` s of flight each, with the default stereo vision path (or the IDEAL
POSITION SENSOR with `--source ideal`). One LocalCluster (worker processes, one thread each,
one per core by default) serves every repetition; its start-up and the first repetition's
imports on the workers are reported apart (the first repetition is a warm-up, not counted).
Prints the median over `--reps` of runs/min and of the simulated-to-wall speed-up of the
whole sweep, with the machine. (A diverging run still counts: it flies its whole duration.)

`--demo`: the README's demo sweep (`DEMO_GRID`: 5 modem latencies × 4 vertex noises = 20 stereo
runs of `--duration` s, default 30, on `--workers`), run as the `sitl sweep` command itself —
a fresh cluster each time, start-up, plot and shutdown included — `--reps` times; with
`--compare DIR` the same command of another checkout (its own `.venv/bin/sitl`, e.g. a
worktree of the base commit) runs alternately with this one, so both see the same host.
Prints, per checkout, each command's wall time, the sweep's own wall time (`sweep.json`) and
the load; then the medians and the ratio.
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
DEMO_GRID = ["modem.latency_ms=0,100,200,300,400", "camera.pixel_noise_px=0,0.5,1,2"]


def demo_command(tree: Path, out: Path, duration: float, workers: int) -> list[str]:
    """The README's demo sweep as `tree`'s own `sitl sweep` command."""
    cmd = [str(tree / ".venv" / "bin" / "sitl"), "sweep"]
    for g in DEMO_GRID:
        cmd += ["--grid", g]
    return cmd + ["--seeds", "1", "--duration", f"{duration:g}", "--out", str(out),
                  "--workers", str(workers), "--no-progress"]


def run_demo(trees: list[Path], reps: int, duration: float, workers: int) -> int:
    """`--demo`: the demo sweep command of each tree, alternately, `reps` times."""
    import json
    import subprocess

    walls: dict[Path, list[float]] = {t: [] for t in trees}
    sweeps: dict[Path, list[float]] = {t: [] for t in trees}
    for rep in range(reps):
        for tree in trees if rep % 2 == 0 else trees[::-1]:
            with tempfile.TemporaryDirectory() as tmp:
                load0 = os.getloadavg()[0]
                t0 = time.perf_counter()
                r = subprocess.run(demo_command(tree, Path(tmp) / "sweep", duration, workers),
                                   cwd=tree, capture_output=True, text=True)
                wall = time.perf_counter() - t0
                if r.returncode != 0:
                    print(f"{tree}: sitl sweep exited {r.returncode}:\n{r.stderr[-2000:]}")
                    return 1
                rec = json.loads((Path(tmp) / "sweep" / "sweep.json").read_text())
            walls[tree].append(wall)
            sweeps[tree].append(rec["wall_time_s"])
            print(f"  {tree}: {rec['runs']} runs ({rec['crashed']} crashed) of {duration:g} s: "
                  f"command {wall:.1f} s, sweep {rec['wall_time_s']:.1f} s; "
                  f"load {load0:.1f} → {os.getloadavg()[0]:.1f}", flush=True)
    for tree in trees:
        print(f"{tree}: median command {statistics.median(walls[tree]):.1f} s, sweep "
              f"{statistics.median(sweeps[tree]):.1f} s ({reps} reps)")
    if len(trees) == 2:
        a, b = (statistics.median(walls[t]) for t in trees)
        sa, sb = (statistics.median(sweeps[t]) for t in trees)
        print(f"this checkout against {trees[1]}: {b / a:.2f}x faster (command), "
              f"{sb / sa:.2f}x faster (sweep)")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--source", choices=["stereo", "ideal"], default="stereo")
    ap.add_argument("--demo", action="store_true",
                    help="the README's 20-run demo sweep, as the sitl sweep command")
    ap.add_argument("--compare", type=Path, metavar="DIR",
                    help="--demo: also run another checkout's command (its .venv), alternately")
    args = ap.parse_args()
    from distributed import Client

    print(f"machine: {describe()}")
    if args.demo:
        here = Path(__file__).resolve().parent.parent
        trees = [here] + ([args.compare.resolve()] if args.compare else [])
        duration = args.duration if "--duration" in sys.argv else 30.0
        print(f"demo sweep: {' × '.join(DEMO_GRID)}, 1 seed, {duration:g} s each, stereo, "
              f"{args.workers} workers; {args.reps} reps")
        return run_demo(trees, args.reps, duration, args.workers)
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
