"""Stereo vision accuracy and speed at the hover point, against what the pixel noise allows.

    .venv/bin/python benchmarks/bench_vision.py [--frames 200]

For pixel noise σ ∈ {0, 0.25, 0.5, 1, 2} px (each target vertex displaced before drawing):
renders stereo pairs at the hover point (0, 1.40, 0.60) m, runs the ground station's whole
per-pair job (detection + geometry), and prints the RMS position error per axis, the
first-order bound propagated from σ through the triangulation and pose fit, their ratio, and
the per-pair processing time (median, p99) on one core.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig  # noqa: E402
from groundstation.vision.stereo_pipeline import position_std_first_order  # noqa: E402
from groundstation.vision_processor import VisionProcessor  # noqa: E402
from protocol.frames import euler_zyx_to_R  # noqa: E402
from protocol.target import TargetGeometry  # noqa: E402

HOVER = np.array([0.0, 1.40, 0.60])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    print(f"machine: {describe()}")
    R = euler_zyx_to_R(0.0, 0.0, 0.0)
    target = TargetGeometry()
    print(f"{'sigma_px':>8} {'rms_x_mm':>9} {'rms_y_mm':>9} {'rms_z_mm':>9} "
          f"{'bound_x':>8} {'bound_y':>8} {'bound_z':>8} {'rms/bound':>9} "
          f"{'located':>8} {'median_ms':>9} {'p99_ms':>7}")
    for sigma in (0.0, 0.25, 0.5, 1.0, 2.0):
        rig = StereoRig.paper_default(options=RenderOptions(pixel_noise_px=sigma))
        calib = rig.calibration()
        vp = VisionProcessor(calib, target)
        rng = np.random.default_rng(1234)
        errs, times = [], []
        truth = None
        for _ in range(args.frames):
            r = rig.render_pair_with_truth(R, HOVER, rng)
            truth = r
            t0 = time.perf_counter()
            res = vp.process(0, r.left, r.right)
            times.append((time.perf_counter() - t0) * 1e3)
            if res.measurement is not None:
                errs.append(np.asarray(res.measurement.position_m) - HOVER)
        e = np.array(errs)
        rms = np.sqrt(np.mean(e**2, axis=0)) if len(e) else np.full(3, np.nan)
        bound = (position_std_first_order(truth.left_true_px, truth.right_true_px, calib,
                                          target, sigma) if sigma > 0 else np.zeros(3))
        ratio = (np.linalg.norm(rms) / np.linalg.norm(bound)) if sigma > 0 else float("nan")
        print(f"{sigma:8.2f} {rms[0]*1e3:9.2f} {rms[1]*1e3:9.2f} {rms[2]*1e3:9.2f} "
              f"{bound[0]*1e3:8.2f} {bound[1]*1e3:8.2f} {bound[2]*1e3:8.2f} {ratio:9.2f} "
              f"{len(e)/args.frames:8.1%} {np.median(times):9.2f} "
              f"{np.percentile(times, 99):7.2f}")
    print("bounds: first-order propagation of sigma through detection-free geometry "
          "(position_std_first_order); rms/bound = |rms| / |bound|")
    return 0


if __name__ == "__main__":
    sys.exit(main())
