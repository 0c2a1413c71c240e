"""Rendering cost of one stereo pair at the hover point, by stage.

    .venv/bin/python benchmarks/bench_render.py [--frames 300] [--runs 5] [--cpu N]

Renders the default rig (`StereoRig.paper_default`, the default `[camera]` degradations:
image noise σ = 2 grey levels, no pixel noise) along the hover's typical motion (the
`bench_vision` path: a 16 mm, 4 s-period circle and ±1° of roll/pitch, 55 ms frames) and
prints, as the median over `--runs` repetitions of the per-repetition median over
`--frames` pairs (wall clock, and the thread's CPU time, which carries much less of a
shared host's contention): the whole pair (`CameraRig.render`, what a session pays per exposure) and
the scene's rasterisation alone (no image-level effects).
Pinned to one core (OpenCV single-threaded), as `bench_vision`.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import pin_to_one_cpu  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last)")
    args = ap.parse_args()
    cpu = pin_to_one_cpu(args.cpu)

    import numpy as np

    from benchmarks.machine import describe
    from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
    from protocol.frames import euler_zyx_to_R

    print(f"machine: {describe()}; pinned to CPU {cpu}")
    hover = np.array([0.0, 1.40, 0.60])
    poses = []
    for k in range(args.frames):
        phase = 2.0 * np.pi * k * 0.055 / 4.0
        poses.append((euler_zyx_to_R(0.0, np.radians(1.0) * np.sin(phase),
                                     np.radians(1.0) * np.cos(phase)),
                      hover + 0.016 * np.array([np.cos(phase), 0.0, np.sin(phase)])))
    rows = {"pair, image noise 2 (a session's exposure)": RenderOptions(image_noise=2.0),
            "pair, no image effects (rasterisation only)": RenderOptions()}
    for label, opt in rows.items():
        rig = StereoRig.paper_default(opt)
        medians, cpu = [], []
        for _ in range(args.runs):
            rng = np.random.default_rng(7)
            for R, p in poses[:10]:  # warm the caches
                rig.render(R, p, rng)
            t, c = [], []
            for R, p in poses:
                t0, c0 = time.perf_counter(), time.thread_time()
                rig.render(R, p, rng)
                t.append(time.perf_counter() - t0)
                c.append(time.thread_time() - c0)
            medians.append(statistics.median(t) * 1e3)
            cpu.append(statistics.median(c) * 1e3)
        print(f"{label:46s} median {statistics.median(medians):6.3f} ms per pair, "
              f"{statistics.median(cpu):6.3f} ms of CPU "
              f"(runs: {', '.join(f'{m:.3f}' for m in medians)})")
    print(f"machine: {describe()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
