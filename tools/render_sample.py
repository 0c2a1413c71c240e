"""Render a sample stereo pair and its calibration, so `groundstation locate` can be tried at once.

    python -m tools.render_sample --out DIR [--x 0 --y 1.40 --z 0.60] [--yaw-deg 0]
        [--pixel-noise 0] [--image-noise 0] [--seed 1]
    groundstation locate --left DIR/left.png --right DIR/right.png \
        --calibration DIR/calibration.yaml

It lives in tools/ because it needs the simulator's renderer (firmware_sim), which the ground
station itself must never import.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
from groundstation.vision.calibration import save_calibration
from protocol.frames import euler_zyx_to_R


def main(argv: Sequence[str] | None = None) -> int:
    """Write DIR/left.png, DIR/right.png, DIR/calibration.yaml and DIR/truth.json."""
    ap = argparse.ArgumentParser(prog="python -m tools.render_sample", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output directory (created if needed)")
    ap.add_argument("--x", type=float, default=0.0, help="aircraft x (m), default 0")
    ap.add_argument("--y", type=float, default=1.40, help="aircraft y (m), default 1.40")
    ap.add_argument("--z", type=float, default=0.60, help="aircraft z (m), default 0.60")
    ap.add_argument("--yaw-deg", type=float, default=0.0, help="ψ (deg)")
    ap.add_argument("--pitch-deg", type=float, default=0.0, help="θ (deg)")
    ap.add_argument("--roll-deg", type=float, default=0.0, help="φ (deg)")
    ap.add_argument("--pixel-noise", type=float, default=0.0, help="vertex noise σ (px)")
    ap.add_argument("--image-noise", type=float, default=0.0, help="sensor noise σ (grey)")
    ap.add_argument("--seed", type=int, default=1, help="random seed")
    args = ap.parse_args(argv)

    try:
        rig = StereoRig.paper_default(RenderOptions(pixel_noise_px=args.pixel_noise,
                                                    image_noise=args.image_noise))
    except ValueError as exc:
        print(f"render_sample: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    R = euler_zyx_to_R(math.radians(args.yaw_deg), math.radians(args.pitch_deg),
                       math.radians(args.roll_deg))
    p = np.array([args.x, args.y, args.z])
    r = rig.render_pair_with_truth(R, p, np.random.default_rng(args.seed))
    cv2.imwrite(str(out / "left.png"), r.left)
    cv2.imwrite(str(out / "right.png"), r.right)
    save_calibration(out / "calibration.yaml", rig.calibration())
    truth = {"position_m": p.tolist(), "yaw_deg": args.yaw_deg, "pitch_deg": args.pitch_deg,
             "roll_deg": args.roll_deg, "vertices_left_px": r.left_true_px.tolist(),
             "vertices_right_px": r.right_true_px.tolist()}
    (out / "truth.json").write_text(json.dumps(truth, indent=2), encoding="utf-8")
    print(f"wrote {out / 'left.png'}, {out / 'right.png'}, {out / 'calibration.yaml'}, "
          f"{out / 'truth.json'}")
    print(f"try: groundstation locate --left {out / 'left.png'} --right {out / 'right.png'} "
          f"--calibration {out / 'calibration.yaml'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
