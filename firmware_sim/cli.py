"""`firmware-sim` — the vehicle process of a two-process session (the vehicle's entry point).

    firmware-sim --mode lockstep|realtime --radio udpin:127.0.0.1:P --ground udpout:127.0.0.1:Q
                 --video-port T --out DIR [--radio-peer HOST:PORT] [--config FILE]
                 [--set section.key=value]...
    firmware-sim --mode realtime --radio /dev/ttyUSB0,57600 --video-port 0 --out DIR
                 (a serial radio, both directions; fixes from a real rig's ground station)

Usually started by `sitl run --mode lockstep|realtime`, which also starts the ground station.
The configuration is the vehicle's (`firmware_sim.vehicle_config`): a session file's ground-
station tables ([vision], [uplink]) are left to the station. A bad configuration exits 2
naming the key. SIGINT/SIGTERM end the flight at once: the logs
and summary.json (``"ended": "interrupted"``) are written, exit 130/143; started by `sitl`,
the process also stops when `sitl` dies (protocol/shutdown.py).
"""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path
from typing import Any

from protocol.cli_format import DefaultsHelpFormatter
from protocol.config import ConfigError


def main(argv: list[str] | None = None) -> int:
    from protocol.shutdown import StopRequest, die_with_parent

    stop = StopRequest()
    stop.install()  # first: a signal during start-up is a clean stop too
    die_with_parent()
    try:
        return _main(argv, stop)
    finally:
        stop.restore()


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="firmware-sim", description=__doc__.split("\n\n")[0],
                                 formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--mode", choices=["lockstep", "realtime"], required=True)
    ap.add_argument("--radio", required=True,
                    help="MCU2's radio: uplink in (udpin:HOST:PORT), or with no --ground a "
                         "two-way connection, e.g. a serial radio /dev/ttyUSB0,57600")
    ap.add_argument("--ground", default="",
                    help="downlink out, udpout:HOST:PORT ('' = back over --radio)")
    ap.add_argument("--radio-peer", default="", metavar="HOST:PORT",
                    help="the paired ground radio: the address the station's uplink comes "
                         "from; datagrams from elsewhere are another transmitter on the "
                         "channel (own airtime and buffer). Default: every sender")
    ap.add_argument("--video-port", type=int, required=True,
                    help="TCP port for the simulated cameras' video link (0 = none: the "
                         "fixes come from a real rig's ground station)")
    ap.add_argument("--video-host", default="127.0.0.1", help="address of the video port")
    ap.add_argument("--out", required=True)
    ap.add_argument("--truth", default="",
                    help="simulator-truth port (HIL_STATE_QUATERNION, 50 Hz), e.g. udpout:H:P")
    ap.add_argument("--signing-key", metavar="FILE",
                    help="MAVLink 2 signing: refuse unsigned, wrongly signed and replayed "
                         "uplink frames (key file format: protocol/signing.py)")
    ap.add_argument("--config", help="TOML file (default: embedded paper defaults)")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="SECTION.KEY=VALUE", help="override one config value")
    return ap


def _check_args(args: argparse.Namespace, out: Path) -> socket.socket | None:
    """Everything the command line names, checked before anything starts: no directory is
    created and no port stays bound when one of them is bad (ValueError naming the flag).
    Returns the video port's listening socket (None for --video-port 0)."""
    from protocol.transports import probe_transport

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {out} exists and is not a directory")
    for flag, conn in (("--radio", args.radio), ("--ground", args.ground),
                       ("--truth", args.truth)):
        if conn:
            probe_transport(conn, flag)
    if args.radio_peer:
        host, _, port = args.radio_peer.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"--radio-peer: expected HOST:PORT, not {args.radio_peer!r}")
    if not 0 <= args.video_port < 65536:
        raise ValueError(f"--video-port: {args.video_port} is not a TCP port (1..65535, "
                         "or 0 for none)")
    if args.mode == "lockstep" and not (
            args.radio.startswith(("udpin:", "udp:", "udpout:")) and args.ground):
        raise ValueError("--radio: lockstep needs a UDP modem (--radio udpin:… with "
                         "--ground udpout:…): it counts the station's datagrams per frame")
    if args.mode == "lockstep" and args.video_port == 0:
        raise ValueError("--video-port: lockstep needs the simulated cameras (not 0)")
    if not args.video_port:
        return None
    try:
        return socket.create_server((args.video_host, args.video_port))
    except OSError as e:
        raise ValueError(f"--video-port: cannot listen on {args.video_host}:"
                         f"{args.video_port}: {e.strerror or e}") from None


def _main(argv: list[str] | None, stop: Any) -> int:
    args = _parser().parse_args(argv)
    from firmware_sim.process import run_vehicle
    from firmware_sim.vehicle_config import load_vehicle_config
    from protocol.signing import SigningKeyError, load_key_file

    try:
        cfg = load_vehicle_config(args.config, args.overrides)
    except ConfigError as e:
        print(f"firmware-sim: {e}", file=sys.stderr)
        return 2
    try:
        key = load_key_file(args.signing_key) if args.signing_key else None
    except SigningKeyError as e:
        print(f"firmware-sim: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        listener = _check_args(args, out)
    except ValueError as e:
        print(f"firmware-sim: {e}", file=sys.stderr)
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
        run_vehicle(cfg, args.mode, out, args.radio, args.ground, listener, args.truth, key,
                    stop, args.radio_peer)
    finally:
        if listener is not None:
            listener.close()
    return stop.exit_status  # 0, or 130/143: run_vehicle has said how it ended


if __name__ == "__main__":
    sys.exit(main())
