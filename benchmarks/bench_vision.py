"""Stereo vision accuracy and speed at the hover point, against what the pixel noise allows.

    .venv/bin/python benchmarks/bench_vision.py [--frames 200] [--cpu N]

For pixel noise σ ∈ {0, 0.25, 0.5, 1, 2} px (each target vertex displaced before drawing):
renders stereo pairs at the hover point (0, 1.40, 0.60) m, runs the ground station's whole
per-pair job (detection + geometry), and prints the RMS error per body axis of the paper's
measurement — the target's gravity centre relative to the aircraft (`vision.pose =
"centroid"`, the default; body x sideways, y along the cameras' axis (depth), z up) — the
first-order bound propagated from σ through the triangulation (numeric, `quantity =
"target_body"`), the closed-form bound of docs/vision_bound.md, their ratio, the RMS of the
6-DoF option's position for comparison, the share of frames located, and the per-pair
processing time (median, p99) on one core, with the medians of its two parts: detection in
both images (det_us) and the stereo geometry (loc_us).

The ground station is configured for the noise it faces: its inlier test assumes the vertex
noise σ_v = max(σ, 0.6 px) (0.6 px, τ = 1.97 px, is the default), so its Sampson threshold is
tau_px = 3.29 σ_v — the chi-square rule of groundstation.vision.stereo_pipeline, which keeps
a correct correspondence with probability 0.999.

The aircraft is not frozen: each frame it sits on the hover's typical motion — a 16 mm,
4 s-period circle about the hover point and ±1° of roll/pitch (the paper hover's rms_xy and
tilt) — and its errors are measured against that frame's true position. The ground station
tracks the target from pair to pair (groundstation.vision_processor: the previous vertices
seed the refinement, a full detection at least every 18 pairs and after any lost track);
`tracked` is the share of pairs found that way, and `cold_ms` the median per pair with
tracking off (every pair fully detected), for comparison. `cpu_ms`, `cold_cpu`: the same
medians in the thread's CPU time — on a host shared with other jobs the wall-clock figures
carry the waits for the core, these much less.

"One core": the process pins itself to one CPU (`--cpu`, default the last one) before
OpenCV starts its thread pool, so OpenCV runs single-threaded as well.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe, pin_to_one_cpu  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last)")
    args = ap.parse_args()
    cpu = pin_to_one_cpu(args.cpu)

    import numpy as np

    from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
    from groundstation.vision.stereo_pipeline import (
        DEFAULT_VERTEX_NOISE_PX,
        position_std_first_order,
    )
    from groundstation.vision_processor import VisionProcessor
    from protocol.frames import euler_zyx_to_R
    from protocol.target import TargetGeometry

    hover = np.array([0.0, 1.40, 0.60])
    print(f"machine: {describe()}; pinned to CPU {cpu}")
    R = euler_zyx_to_R(0.0, 0.0, 0.0)
    target = TargetGeometry()
    print(f"{'sigma_px':>8} {'tau_px':>6} {'rms_x_mm':>9} {'rms_y_mm':>9} {'rms_z_mm':>9} "
          f"{'bound_x':>8} {'bound_y':>8} {'bound_z':>8} {'closed_y':>8} {'ratio_x':>7} "
          f"{'ratio_y':>7} {'ratio_z':>7} {'6dof_mm':>8} "
          f"{'located':>8} {'median_ms':>9} {'p99_ms':>7} {'det_us':>7} {'loc_us':>7} "
          f"{'tracked':>7} {'cold_ms':>7} {'cpu_ms':>6} {'cold_cpu':>8}")
    centre = np.asarray(target.centre_m, dtype=float)
    for sigma in (0.0, 0.25, 0.5, 1.0, 2.0):
        rig = StereoRig.paper_default(options=RenderOptions(pixel_noise_px=sigma))
        calib = rig.calibration()
        vp = VisionProcessor(calib, target, vertex_noise_px=max(sigma, DEFAULT_VERTEX_NOISE_PX))
        cold = VisionProcessor(calib, target,
                               vertex_noise_px=max(sigma, DEFAULT_VERTEX_NOISE_PX))
        cold.redetect_every = 0  # tracking off: every pair fully detected
        # The 6-DoF option's own station (the centroid one skips the fit it does not send).
        six = VisionProcessor(calib, target, vertex_noise_px=max(sigma, DEFAULT_VERTEX_NOISE_PX),
                              pose="6dof")
        rng = np.random.default_rng(1234)
        truth = rig.render_pair_with_truth(R, hover, rng)
        m = _along_the_hover(rig, vp, cold, six, args.frames, hover, centre, rng)
        errs, errs6, times, det, loc, cold_times, cpu_times, cold_cpu = (
            m[k] for k in ("errs", "errs6", "times", "det", "loc", "cold_times", "cpu_times",
                           "cold_cpu"))
        e = np.array(errs)
        rms = np.sqrt(np.mean(e**2, axis=0)) if len(e) else np.full(3, np.nan)
        rms6 = float(np.sqrt(np.mean(np.sum(np.array(errs6)**2, axis=1)))) if errs6 else np.nan
        bound = (position_std_first_order(truth.left_true_px, truth.right_true_px, calib,
                                          target, sigma, quantity="target_body")
                 if sigma > 0 else np.zeros(3))
        cam = hover + R @ rig.left.t_BC  # the left camera, looking along body −y
        closed = centre_depth_bound(sigma, float(abs(cam[1] - centre[1])),
                                    calib.K1[0, 0], float(np.linalg.norm(calib.T)))
        ratio = rms / bound if sigma > 0 else np.full(3, np.nan)
        loc_ok = [x for x in loc if x == x]
        print(f"{sigma:8.2f} {vp.inlier_threshold_px:6.2f} {rms[0]*1e3:9.2f} {rms[1]*1e3:9.2f} "
              f"{rms[2]*1e3:9.2f} {bound[0]*1e3:8.2f} {bound[1]*1e3:8.2f} {bound[2]*1e3:8.2f} "
              f"{closed*1e3:8.2f} {ratio[0]:7.2f} {ratio[1]:7.2f} {ratio[2]:7.2f} "
              f"{rms6*1e3:8.1f} {len(e)/args.frames:8.1%} {np.median(times):9.2f} "
              f"{np.percentile(times, 99):7.2f} {np.median(det):7.0f} "
              f"{np.median(loc_ok) if loc_ok else float('nan'):7.0f} "
              f"{vp.tracked / args.frames:7.0%} {np.median(cold_times):7.2f} "
              f"{np.median(cpu_times):6.2f} {np.median(cold_cpu):8.2f}")
    print("bounds: first-order propagation of sigma through detection-free geometry "
          "(position_std_first_order, quantity='target_body'), per body axis; closed_y: "
          "Z^2/(f b)·sigma·sqrt(2/8), the depth term of docs/vision_bound.md; ratio = rms / "
          "bound per axis; 6dof_mm: |rms| of the 6-DoF option's position; tau_px: the inlier "
          "test's Sampson threshold for the assumed vertex noise max(sigma, 0.6 px)")
    return 0


def _along_the_hover(rig, vp, cold, six, frames, hover, centre, rng) -> dict:  # noqa: ANN001
    """Per frame along the hover's motion: the tracking station's errors and times (wall and
    thread CPU), the cold station's times, the 6-DoF station's errors."""
    import numpy as np

    from protocol.frames import euler_zyx_to_R

    m: dict[str, list] = {k: [] for k in ("errs", "errs6", "times", "det", "loc", "cold_times",
                                          "cpu_times", "cold_cpu")}
    for k in range(frames):
        phase = 2.0 * np.pi * k * 0.055 / 4.0  # 55 ms frames on a 4 s period
        pos = hover + 0.016 * np.array([np.cos(phase), 0.0, np.sin(phase)])
        R_k = euler_zyx_to_R(0.0, np.radians(1.0) * np.sin(phase),
                             np.radians(1.0) * np.cos(phase))
        r = rig.render_pair_with_truth(R_k, pos, rng)
        t0, c0 = time.perf_counter(), time.thread_time()
        res = vp.process(0, r.left, r.right)
        m["times"].append((time.perf_counter() - t0) * 1e3)
        m["cpu_times"].append((time.thread_time() - c0) * 1e3)
        t0, c0 = time.perf_counter(), time.thread_time()
        cold.process(0, r.left, r.right)
        m["cold_times"].append((time.perf_counter() - t0) * 1e3)
        m["cold_cpu"].append((time.thread_time() - c0) * 1e3)
        m["det"].append(res.detect_ms * 1e3)
        m["loc"].append(res.locate_ms * 1e3)
        if res.sighting is not None:
            true_body = R_k.T @ (centre - pos)
            m["errs"].append(np.asarray(res.sighting.position_body_m) - true_body)
        res6 = six.process(0, r.left, r.right)
        if res6.measurement is not None:
            m["errs6"].append(np.asarray(res6.measurement.position_m) - pos)
    return m


def centre_depth_bound(sigma_px: float, depth_m: float, f_px: float, baseline_m: float,
                       vertices: int = 8) -> float:
    """σ of the centre's depth from the disparities of `vertices` points (docs/vision_bound.md):
    Z²/(f b) · √2 σ / √vertices (rectified rig, i.i.d. N(0, σ²) on every coordinate)."""
    return depth_m ** 2 / (f_px * baseline_m) * (2.0 ** 0.5) * sigma_px / vertices ** 0.5


if __name__ == "__main__":
    sys.exit(main())
