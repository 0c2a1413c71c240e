"""Seed 003's landing pad seen by the downward camera: corner accuracy, pose and velocity error.

    .venv/bin/python benchmarks/bench_pad_vision.py [--trials 20] [--seed 0] [--cpu N]
                                                    [--pad-side 0.6] [--d0 1.0]

Setting: the default pad (protocol.landing_pad: 0.6 m, H, marker), the default camera
(firmware_sim.vehicle.pad_scene.down_camera: 640×480, 60°, f = 554.3 px, looking down),
sensor noise σ = 2 grey levels. The reference image is taken at the desired pose, level,
1 m above the pad's centre (d0 = 1 m; `--d0`), and detected once. `--pad-side` scales the
whole pattern (LandingPadGeometry.scaled). A height from which the pad cannot be in view
whole prints "not in view". Each trial draws a current pose at
the given height: any heading, tilted 0–15° about a random horizontal axis, the optical axis
meeting the ground within ±0.1·h of the pad's centre, the whole pad in view (4 px margin).

Tables (medians and 95th percentiles over the trials):

1. **vs height and pixel noise** — σ ∈ {0, 1, 2, 4} px *drawn* into the image (each corner
   displaced before rendering, the project's "pixel noise"): share of frames found, the
   detector's own error (detected − drawn, RMS px), the error against the true projection
   (RMS px), and the pose error of §3.1 + §6.1 against the true relative pose (rotation angle
   °, position mm).
2. **vs height and pixel noise on the correspondences** — the seed's §6.2 model: σ added to
   the detected corners of the current image (the reference is stored, not re-measured).
3. **differential algorithm vs height** — two frames 1/30 s apart through the same pose, body
   rates 0.3 rad/s and speed 0.5 m/s in random directions; image velocities from the
   detected corners' displacements (and, for comparison, from pyramidal Lucas–Kanade
   tracks); errors of ω (rad/s) and v (m/s).
4. **cost per frame** — median (5 rounds) on one core of: rendering, detection, and the two
   estimators with the disambiguation (landing_estimate with image velocities); wall and
   CPU time (on a loaded machine the wall time includes waiting for the core).
5. **first-principles check** (no rendering): exact projections of the pad + σ = 1 px on the
   current corners, level camera straight above the reference (a vertical offset, the weak
   case) and tilted 15° toward the pad from the side, against the estimate
   δθ ≈ σ / (f θ² √m) of docs/seed003_landing.md (θ the pad's angular half-size, m corners).

Accuracy figures do not depend on the machine; the cost table does (printed with its load).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe, pin_to_one_cpu  # noqa: E402

HEIGHTS = (1.0, 2.0, 3.0, 4.0, 5.0)
SIGMAS = (0.0, 1.0, 2.0, 4.0)
DT = 1.0 / 30.0



def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=20, help="poses per table cell (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last)")
    ap.add_argument("--pad-side", type=float, default=0.6, help="pad side (m), default 0.6")
    ap.add_argument("--d0", type=float, default=1.0,
                    help="height of the reference (desired) pose above the pad (m)")
    args = ap.parse_args()
    for name, ok in (("--trials", args.trials >= 1), ("--pad-side", args.pad_side > 0),
                     ("--d0", args.d0 > 0)):
        if not ok:
            print(f"bench_pad_vision: {name} must be > 0", file=sys.stderr)
            return 2
    D0 = args.d0
    cpu = pin_to_one_cpu(args.cpu)

    import numpy as np

    from firmware_sim.vehicle.pad_scene import (
        DEFAULT_SENSOR_NOISE_GREY,
        PadScene,
        down_camera,
        render_pad_view,
    )
    from groundstation.vision.landing_disambiguation import landing_estimate
    from groundstation.vision.pad_detection import (
        correspond,
        detect_pad,
        image_velocities,
        to_calibrated,
        track_corners,
    )
    from groundstation.vision.so3 import exp_so3, rotation_angle
    from protocol.frames import euler_zyx_to_R
    from protocol.landing_pad import LandingPadGeometry

    pad = LandingPadGeometry()
    pad = pad.scaled(args.pad_side / pad.side_m)
    cam, scene = down_camera(), PadScene(pad=pad)
    K = cam.K
    n_F = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(args.seed)
    R_ref, p_ref = np.eye(3), np.array([0.0, 0.0, -D0])
    R_wc0 = R_ref @ cam.R_BC

    def render(R, p, corner_noise=None):
        return render_pad_view(cam, scene, R, p, corner_noise_px=corner_noise,
                               noise_grey=DEFAULT_SENSOR_NOISE_GREY, rng=rng)

    ref = detect_pad(render(R_ref, p_ref).image, pad)
    if not ref.found:
        print(f"bench_pad_vision: the reference image gave {ref.reason}", file=sys.stderr)
        return 1

    def draw_pose(h):
        for _ in range(200):
            tilt, tdir = math.radians(rng.uniform(0, 15)), rng.uniform(0, 2 * math.pi)
            R = euler_zyx_to_R(rng.uniform(-math.pi, math.pi), tilt * math.cos(tdir),
                               tilt * math.sin(tdir))
            axis = R @ cam.R_BC[:, 2]
            p = -axis * (h / axis[2])
            p[:2] += rng.uniform(-0.1, 0.1, 2) * h
            uv = cam.project(scene.pad.features_world(), R, p)
            if np.all(np.isfinite(uv)) and np.all(uv > 4) and np.all(uv < [635, 475]):
                return R, p
        return None

    def truth(R, p):
        R_wc = R @ cam.R_BC
        return R_wc0.T @ R_wc, R_wc0.T @ (p - p_ref)

    def pose_error(x_ref_px, x_cur_px, R, p):
        est = landing_estimate(to_calibrated(x_ref_px, K), to_calibrated(x_cur_px, K), D0, n_F)
        Rt, pt = truth(R, p)
        return math.degrees(rotation_angle(est.R.T @ Rt)), 1e3 * np.linalg.norm(est.p - pt)

    def med95(a):
        a = np.asarray(a, float)
        a = a[np.isfinite(a)]
        if a.size == 0:
            return "—"
        return f"{np.median(a):.3g} / {np.percentile(a, 95):.3g}"

    def rms(e):
        e = np.asarray(e, float)
        e = e[np.all(np.isfinite(e), axis=1)]
        return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))) if e.size else math.nan

    print(f"machine: {describe()}" + (f" (pinned to CPU {cpu})" if cpu is not None else ""))
    print(f"camera {cam.width}×{cam.height}, f = {cam.fx:.1f} px; pad {scene.pad.side_m} m; "
          f"sensor noise σ = {DEFAULT_SENSOR_NOISE_GREY} grey; reference at d0 = {D0} m; "
          f"{args.trials} poses per cell, seed {args.seed}")

    # -- 1 and 2: corner accuracy and pose error vs height and pixel noise ----------------------
    rows_drawn, rows_corr = [], []
    in_view = {h: draw_pose(h) is not None for h in HEIGHTS}
    for h in HEIGHTS:
        if not in_view[h]:
            rows_drawn.append((h, None))
            rows_corr.append((h, None))
            continue
        for sigma in SIGMAS:
            found = marker = 0
            det_drawn, det_true, eR, ep, eR2, ep2 = [], [], [], [], [], []
            for _ in range(args.trials):
                R, p = draw_pose(h)
                noise = rng.normal(0, sigma, (20, 2)) if sigma > 0 else None
                view = render(R, p, noise)
                det = detect_pad(view.image, pad)
                if det.found:
                    found += 1
                    marker += bool(np.all(np.isfinite(det.corners_px[16:])))
                    det_drawn.append(det.corners_px - view.corners_drawn_px)
                    det_true.append(det.corners_px - view.corners_true_px)
                    m = correspond(ref, det)
                    a, b = pose_error(m.x_ref_px, m.x_cur_px, R, p)
                    eR.append(a)
                    ep.append(b)
                # the seed's model: clean image, σ on the detected correspondences
                clean = view if sigma == 0 else render(R, p)
                det0 = det if sigma == 0 else detect_pad(clean.image, pad)
                if det0.found:
                    m = correspond(ref, det0)
                    noisy = m.x_cur_px + rng.normal(0, sigma, m.x_cur_px.shape)
                    a, b = pose_error(m.x_ref_px, noisy, R, p)
                    eR2.append(a)
                    ep2.append(b)
            dd = np.vstack(det_drawn) if det_drawn else np.full((1, 2), np.nan)
            dt_ = np.vstack(det_true) if det_true else np.full((1, 2), np.nan)
            rows_drawn.append((h, sigma, 100.0 * found / args.trials,
                               100.0 * marker / args.trials, rms(dd),
                               float(np.nanmax(np.hypot(*dd.T))) if det_drawn else math.nan,
                               rms(dt_), med95(eR), med95(ep)))
            rows_corr.append((h, sigma, med95(eR2), med95(ep2)))

    print("\n1. pixel noise drawn into the image (corners displaced before rendering)")
    print("| h m | σ px | found % | marker % | det−drawn RMS px | det−drawn max px | "
          "det−true RMS px | R ° (med / 95 %) | p mm (med / 95 %) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows_drawn:
        if row[1] is None:
            print(f"| {row[0]:g} | — | not in view | | | | | | |")
            continue
        h, s, f, mk, r1, mx, r2, a, b = row
        print(f"| {h:g} | {s:g} | {f:.0f} | {mk:.0f} | {r1:.3f} | {mx:.3f} | {r2:.3f} | {a} "
              f"| {b} |")
    print("\n2. pixel noise on the correspondences (the seed's §6.2 model)")
    print("| h m | σ px | R ° (med / 95 %) | p mm (med / 95 %) |")
    print("|---|---|---|---|")
    for row in rows_corr:
        if row[1] is None:
            print(f"| {row[0]:g} | — | not in view | |")
            continue
        h, s, a, b = row
        print(f"| {h:g} | {s:g} | {a} | {b} |")

    # -- 3: differential algorithm -----------------------------------------------------------
    print(f"\n3. differential algorithm, two frames {1e3 * DT:.1f} ms apart, |ω| = 0.3 rad/s, "
          "|ṗ| = 0.5 m/s")
    print("| h m | found % | ω rad/s (med / 95 %) | v m/s (med / 95 %) | "
          "ω LK (med / 95 %) | v LK (med / 95 %) |")
    print("|---|---|---|---|---|---|")
    for h in HEIGHTS:
        if not in_view[h]:
            print(f"| {h:g} | not in view | | | | |")
            continue
        ew, ev, ewl, evl = [], [], [], []
        ok_n = 0
        for _ in range(args.trials):
            R, p = draw_pose(h)
            w_b = rng.normal(size=3)
            w_b *= 0.3 / np.linalg.norm(w_b)
            v_w = rng.normal(size=3)
            v_w *= 0.5 / np.linalg.norm(v_w)
            views = [render(R @ exp_so3(w_b * t), p + v_w * t) for t in (-DT / 2, DT / 2)]
            d0, d1 = (detect_pad(v.image, pad) for v in views)
            if not (d0.found and d1.found):
                continue
            ok_n += 1
            R_wc = R @ cam.R_BC
            w_true, v_true = cam.R_BC.T @ w_b, R_wc.T @ v_w
            ids = np.flatnonzero(np.all(np.isfinite(d0.corners_px), axis=1)
                                 & np.all(np.isfinite(d1.corners_px), axis=1)
                                 & np.all(np.isfinite(ref.corners_px), axis=1))
            tracked, good = track_corners(views[0].image, views[1].image, d0.corners_px[ids])
            for cur, errs in ((d1.corners_px[ids], (ew, ev)), (tracked, (ewl, evl))):
                if cur is tracked and not good.all():
                    continue
                x, x_dot = image_velocities(d0.corners_px[ids], cur, DT, K)
                est = landing_estimate(to_calibrated(ref.corners_px[ids], K), x, D0, n_F, x_dot)
                errs[0].append(np.linalg.norm(est.omega - w_true))
                errs[1].append(np.linalg.norm(est.v - v_true))
        print(f"| {h:g} | {100.0 * ok_n / args.trials:.0f} | {med95(ew)} | {med95(ev)} | "
              f"{med95(ewl)} | {med95(evl)} |")

    # -- 4: cost -------------------------------------------------------------------------------
    print("\n4. cost per frame on one core, wall / CPU (median of 5 rounds × 10 frames, µs)")
    print("| h m | render | detect | landing_estimate (A, B, disambiguation) |")
    print("|---|---|---|---|")

    def timed(fn):
        wall, cpu = [], []
        for _ in range(5):
            t, c = time.perf_counter(), time.process_time()
            for _ in range(10):
                fn()
            wall.append((time.perf_counter() - t) / 10)
            cpu.append((time.process_time() - c) / 10)
        return f"{1e6 * np.median(wall):.0f} / {1e6 * np.median(cpu):.0f}"

    for h in (1.0, 3.0, 5.0):
        if not in_view.get(h, False):
            continue
        R, p = draw_pose(h)
        view = render(R, p)
        det = detect_pad(view.image, pad)
        m = correspond(ref, det)
        x0, x1 = to_calibrated(m.x_ref_px, K), to_calibrated(m.x_cur_px, K)
        x_dot = rng.normal(0, 0.01, x1.shape)
        print(f"| {h:g} | {timed(lambda R=R, p=p: render(R, p))} | "
              f"{timed(lambda v=view: detect_pad(v.image, pad))} | "
              f"{timed(lambda a=x0, b=x1, c=x_dot: landing_estimate(a, b, D0, n_F, c))} |")

    # -- 5: first-principles check ----------------------------------------------------------
    print("\n5. first-principles check: exact corners + σ = 1 px on the current ones, 300 draws")
    print("| h m | θ (pad half-angle) | R ° vertical offset (median) | R ° 15° from the side "
          "(median) | σ/(f θ² √m) ° |")
    print("|---|---|---|---|---|")
    P = pad.features_world()
    x_ref = to_calibrated(cam.project(P, R_ref, p_ref), K)
    for h in HEIGHTS:
        meds = []
        for tilt in (0.0, math.radians(15)):
            R = euler_zyx_to_R(0.3, tilt * math.cos(1.0), tilt * math.sin(1.0))
            axis = R @ cam.R_BC[:, 2]
            p = -axis * (h / axis[2])
            uv = cam.project(P, R, p)
            if not (np.all(np.isfinite(uv)) and np.all(uv > 0) and np.all(uv < [639, 479])):
                meds.append(math.nan)
                continue
            Rt, _ = truth(R, p)
            e = []
            for _ in range(300):
                x = to_calibrated(uv + rng.normal(0, 1.0, uv.shape), K)
                est = landing_estimate(x_ref, x, D0, n_F)
                e.append(math.degrees(rotation_angle(est.R.T @ Rt)))
            meds.append(float(np.median(e)))
        theta = (pad.side_m / 2) / h
        pred = math.degrees(1.0 / (cam.fx * theta ** 2 * math.sqrt(len(P))))
        print(f"| {h:g} | {theta:.3f} | {meds[0]:.2f} | {meds[1]:.2f} | {pred:.2f} |")
    print(f"\nmachine after the run: {describe()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
