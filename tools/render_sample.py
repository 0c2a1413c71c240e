"""Render a sample stereo pair and its calibration, so `groundstation locate` can be tried at once.

    python -m tools.render_sample --out DIR [--x 0 --y 1.40 --z 0.60] [--yaw-deg 0]
        [--pixel-noise 0] [--image-noise 0] [--seed 1]
    groundstation locate --left DIR/left.png --right DIR/right.png \
        --calibration DIR/calibration.yaml
    python -m tools.render_sample --out DIR --frames 90     # + DIR/left.avi, DIR/right.avi
    groundstation run --calibration DIR/calibration.yaml --cameras DIR/left.avi,DIR/right.avi \
        --modem udpout:127.0.0.1:14560 --duration 5

With `--frames N` it also writes two lossless videos (FFV1 in AVI, what cv2.VideoCapture
reads) of N pairs, 55 ms apart, with the aircraft swaying ±2 cm along x and y about the given
position: the input of `groundstation run --cameras` without a rig.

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

from firmware_sim.vehicle.camera_rig import build_rig
from firmware_sim.vehicle.image_model import RenderOptions
from firmware_sim.vehicle.stereo_rig import StereoRig
from groundstation.vision.calibration import save_calibration
from protocol.config import ConfigError
from protocol.frames import euler_zyx_to_R
from tools.config import load_config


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
    ap.add_argument("--config", help="session TOML whose camera rig renders (default: the "
                    "paper's stereo pair)")
    ap.add_argument("--frames", type=int, default=1,
                    help="with N > 1, also DIR/left.avi and DIR/right.avi of N pairs")
    args = ap.parse_args(argv)
    if args.frames < 1:
        print("render_sample: error: --frames must be ≥ 1", file=sys.stderr)
        return 2

    try:
        rig = build_rig(load_config(args.config).cameras,
                        RenderOptions(pixel_noise_px=args.pixel_noise,
                                      image_noise=args.image_noise))
    except (ConfigError, ValueError) as exc:
        print(f"render_sample: error: {exc}", file=sys.stderr)
        return 2
    if not isinstance(rig, StereoRig):
        print("render_sample: error: the configured rig is not a stereo pair", file=sys.stderr)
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
    if args.frames > 1:
        _videos(out, rig, R, p, args.frames, np.random.default_rng(args.seed + 1))
    print(f"wrote {out / 'left.png'}, {out / 'right.png'}, {out / 'calibration.yaml'}, "
          f"{out / 'truth.json'}")
    print(f"try: groundstation locate --left {out / 'left.png'} --right {out / 'right.png'} "
          f"--calibration {out / 'calibration.yaml'}")
    return 0


def _videos(out: Path, rig: StereoRig, R: np.ndarray, p: np.ndarray, n: int,
            rng: np.random.Generator) -> None:
    """DIR/left.avi, DIR/right.avi: `n` pairs at the camera's 55 ms, a ±2 cm sway."""
    w, h = rig.left.width, rig.left.height
    fourcc = cv2.VideoWriter_fourcc(*"FFV1")  # lossless: vision sees what was rendered
    writers = [cv2.VideoWriter(str(out / f"{side}.avi"), fourcc, 1e6 / 55_000, (w, h))
               for side in ("left", "right")]
    if not all(wr.isOpened() for wr in writers):
        raise RuntimeError("OpenCV cannot write FFV1 video here")
    try:
        for k in range(n):
            phase = 2 * math.pi * k / 36  # one sway every ~2 s
            pos = p + np.array([0.02 * math.sin(phase), 0.02 * math.cos(phase), 0.0])
            left, right = rig.render_pair(R, pos, rng)
            writers[0].write(left)
            writers[1].write(right)
    finally:
        for wr in writers:
            wr.release()
    print(f"wrote {out / 'left.avi'}, {out / 'right.avi'} ({n} pairs)")


if __name__ == "__main__":
    sys.exit(main())
