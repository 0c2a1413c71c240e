"""`firmware-sim` — the vehicle process of a two-process session.

    firmware-sim --mode lockstep|realtime --radio udpin:127.0.0.1:P --ground udpout:127.0.0.1:Q
                 --video-port T --out DIR [--config FILE] [--set section.key=value]...

Usually started by `sitl run --mode lockstep|realtime`, which also starts the ground station.
A bad configuration exits 2 naming the key.
"""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

from protocol.config import ConfigError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="firmware-sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=["lockstep", "realtime"], required=True)
    ap.add_argument("--radio", required=True, help="uplink in (MCU2's radio), udpin:HOST:PORT")
    ap.add_argument("--ground", required=True, help="downlink out, udpout:HOST:PORT")
    ap.add_argument("--video-port", type=int, required=True, help="TCP port for the video link")
    ap.add_argument("--video-host", default="127.0.0.1")
    ap.add_argument("--out", required=True)
    ap.add_argument("--truth", default="",
                    help="simulator-truth port (HIL_STATE_QUATERNION, 50 Hz), e.g. udpout:H:P")
    ap.add_argument("--config")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    from firmware_sim.process import run_vehicle
    from tools.config import load_config
    from tools.session import build_summary, write_timing

    try:
        cfg = load_config(args.config, args.overrides)
    except ConfigError as e:
        print(f"firmware-sim: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    listener = socket.create_server((args.video_host, args.video_port))
    try:
        run_vehicle(cfg, args.mode, out, args.radio, args.ground, listener, build_summary,
                    write_timing, args.truth)
    finally:
        listener.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
