"""`python -m firmware_sim.computers ROLE …`: one computer of the octorotor as a process.

    plant --control @NAME --out DIR --pwm unix:@A --pwm unix:@B --video-port P
    mcu1  --control @NAME --out DIR --can CAN --pwm unix:@A --imu SERIAL --status unix:@S
          --cmd unix:@C
    mcu2  --control @NAME --out DIR --can CAN --pwm unix:@B --status unix:@S --cmd unix:@C
          --radio udpin:… --ground udpout:… [--radio-peer HOST:PORT] [--signing-key FILE]

Each takes `--config FILE` and `--set SECTION.KEY=VALUE` as `firmware-sim` does, and runs in
lockstep under the coordinator on `--control` (a Unix stream socket; "@" = abstract name),
or with `--mode realtime` on the wall clock from the instant the supervisor gives there.
`--imu` is a pyserial URL or device (the plant's pty slave path by default; a real serial
port puts a real IMU on MCU1); `--can` a CAN connection string
(`protocol.transports.can_node`: `udp_multicast:GROUP,PORT`, `socketcan:vcan0`).
Bad input exits 2 naming the flag or key.
"""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

from protocol.config import ConfigError


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m firmware_sim.computers")
    ap.add_argument("role", choices=["plant", "mcu1", "mcu2"])
    ap.add_argument("--control", required=True, help="the coordinator's Unix socket")
    ap.add_argument("--out", required=True, help="session directory")
    ap.add_argument("--config", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--pwm", action="append", default=[], help="PWM record socket(s)")
    ap.add_argument("--can", default="", help="CAN connection string")
    ap.add_argument("--imu", default="", help="MCU1's IMU serial port (pyserial URL)")
    ap.add_argument("--status", default="", help="MCU1 → MCU2 status record socket")
    ap.add_argument("--cmd", default="", help="MCU2 → MCU1 GCS command record socket")
    ap.add_argument("--radio", default="")
    ap.add_argument("--ground", default="")
    ap.add_argument("--radio-peer", default="")
    ap.add_argument("--video-port", type=int, default=0)
    ap.add_argument("--signing-key", default="")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    return ap


def main(argv: list[str] | None = None) -> int:
    from protocol.shutdown import die_with_parent

    die_with_parent()
    args = _parser().parse_args(argv)
    from firmware_sim.vehicle_config import load_vehicle_config
    from protocol.signing import SigningKeyError, load_key_file
    from protocol.transports.can_node import parse_can

    name = f"{args.role}"
    try:
        cfg = load_vehicle_config(args.config, args.overrides)
        key = load_key_file(args.signing_key) if args.signing_key else None
        if args.role != "plant" and args.can:
            parse_can(args.can)
        if args.role == "plant" and len(args.pwm) != 2:
            raise ValueError("--pwm: the plant takes two PWM sockets (MCU1's, MCU2's)")
    except (ConfigError, SigningKeyError, ValueError) as e:
        print(f"{name}: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if args.role == "plant":
        from firmware_sim.computers.plant import PlantNode

        listener = socket.create_server(("127.0.0.1", args.video_port)) \
            if args.video_port else None
        node = PlantNode(cfg, out, args.control, args.pwm, listener, args.mode)
        if listener is not None:
            node.accept_station()
    elif args.role == "mcu1":
        from firmware_sim.computers.mcu import Mcu1Node

        node = Mcu1Node(cfg, out, args.control, args.can, args.pwm[0], args.imu, args.status,
                        args.mode, args.cmd)
    else:
        from firmware_sim.computers.mcu import Mcu2Node

        node = Mcu2Node(cfg, out, args.control, args.can, args.pwm[0], args.status,
                        args.radio, args.ground, args.radio_peer, key, args.mode, args.cmd)
    try:
        node.run()
    except EOFError:
        print(f"{name}: the coordinator went away; stopping", file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
