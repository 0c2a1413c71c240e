"""The ground station's command line: `groundstation locate`, `calibrate`, `run`, `replay`.

    groundstation locate --left L.png --right R.png --calibration C.yaml [--target T.toml]
                         [--attitude PSI,THETA,PHI]
        Detect the target's 8 vertices in both images and print ONE JSON object: the paper's
        measurement — target_body_m (the target's gravity centre relative to the aircraft,
        body frame), target_camera_m, centre_pairs, and with --attitude (deg) the position it
        gives, position_from_centre_m — then the 6-DoF fit's position_m and yaw_deg, points_m,
        inliers, reprojection_error_px, fundamental_residual_px, time_ms (detection +
        geometry, excluding file I/O).
    groundstation calibrate --pairs DIR --pattern 9x6 --square 0.025 --out C.yaml
        Stereo calibration from chessboard pairs DIR/left_*.png, DIR/right_*.png; prints the
        RMS reprojection error.
    groundstation run [--calibration C.yaml] (--video HOST:PORT | --cameras L,R | --pairs DIR)
                      (--modem CONN | --downlink CONN --uplink CONN) [--gcs CONN] [--out DIR]
        The ground PC as a process: frames from the simulator, two cameras (or video files)
        or recorded pairs; fixes up the modem (any connection string, e.g. a serial radio
        /dev/ttyUSB0,57600), telemetry to a GCS port (groundstation/run_loop.py). SIGINT /
        SIGTERM stop it cleanly (exit 130 / 143).
    groundstation replay DIR [--calibration C.yaml] [--vertex-noise PX | --inlier-threshold PX]
                         [--out FILE]
        Run the pairs a session recorded (`sitl run --record-frames`) through vision again;
        print frames, located, RMS error vs truth per axis and max |replay − recorded| (0 with
        the recorded settings); write DIR/replay.csv (groundstation/replay.py).

A sample input to try `locate` at once: `python -m tools.render_sample --out DIR` (it needs the
simulator, so it lives in tools/, not here: the ground station imports only `protocol`).

Exit status: 0 success; 1 target not found / not located / calibration failed / a camera
stopped delivering (one line on stderr says which image and why); 2 unusable input (missing
or corrupt image, mismatched image sizes, image size not the calibration's, calibration file
with a missing or bad key, bad target file, bad arguments); 3 an internal error; 130 / 143
`run` stopped by SIGINT / SIGTERM. Never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from groundstation.frame_source import FileFrameSource, FrameSourceError, read_image
from groundstation.vision.calibration import (
    CalibrationError,
    StereoCalibration,
    calibrate_stereo,
    load_calibration,
    save_calibration,
)
from groundstation.vision.detection import detect_target_vertices
from groundstation.vision.stereo_pipeline import locate_from_points
from protocol.cli_format import DefaultsHelpFormatter
from protocol.frames import euler_zyx_to_R
from protocol.target import TargetGeometry

PROG = "groundstation"


class UsageError(Exception):
    """Unusable input: exit status 2."""


class NotFound(Exception):
    """The target (or a calibration board) was not found: exit status 1."""


# --------------------------------------------------------------------------------------------
# Target file
# --------------------------------------------------------------------------------------------


def load_target(path: str | Path) -> TargetGeometry:
    """TargetGeometry from a TOML file of its fields (top level, or under a [target] table).

    Unknown keys and bad values are UsageErrors naming the key.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise UsageError(f"target file not found: {p}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read target file {p}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"target file {p} is not valid TOML: {exc}") from exc
    if set(data) == {"target"} and isinstance(data["target"], dict):
        data, prefix = data["target"], "target."
    else:
        prefix = ""
    known = {f.name: f for f in fields(TargetGeometry)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in known:
            raise UsageError(f"target file {p}: unknown key '{prefix}{key}' "
                             f"(known: {', '.join(known)})")
        kwargs[key] = _target_value(p, prefix + key, key, value)
    try:
        return TargetGeometry(**kwargs)
    except ValueError as exc:
        raise UsageError(f"target file {p}: {exc}") from exc


def _target_value(p: Path, full_key: str, key: str, value: Any) -> Any:
    def bad(what: str) -> UsageError:
        return UsageError(f"target file {p}: key '{full_key}' must be {what}")

    def number(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise bad("a finite number" if key.endswith("_m") else "numbers")
        return float(v)

    if key == "centre_m":
        if not isinstance(value, list) or len(value) != 3:
            raise bad("a list of 3 numbers (m)")
        return tuple(number(v) for v in value)
    if key == "rotation":
        if not (isinstance(value, list) and len(value) == 3
                and all(isinstance(c, list) and len(c) == 3 for c in value)):
            raise bad("3 columns of 3 numbers (the target axes in the scenario frame)")
        cols = tuple(tuple(number(v) for v in c) for c in value)
        R = np.array(cols, dtype=float).T
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise bad("a rotation (orthonormal columns, right-handed)")
        return cols
    v = number(value)
    if v <= 0:
        raise bad("a positive number (m)")
    return v


# --------------------------------------------------------------------------------------------
# locate
# --------------------------------------------------------------------------------------------


def _json_number(x: float) -> float | None:
    return None if not math.isfinite(float(x)) else float(x)


def cmd_locate(args: argparse.Namespace) -> int:
    """Detect, triangulate, print one JSON object (see the module docstring)."""
    try:
        calib = load_calibration(args.calibration)
    except CalibrationError as exc:
        raise UsageError(str(exc)) from exc
    target = load_target(args.target) if args.target else TargetGeometry()
    try:
        left = read_image(args.left)
        right = read_image(args.right)
    except FrameSourceError as exc:
        raise UsageError(str(exc)) from exc
    if left.shape != right.shape:
        raise UsageError(f"image sizes differ: {args.left} is {left.shape[1]}×{left.shape[0]}, "
                         f"{args.right} is {right.shape[1]}×{right.shape[0]}")
    w, h = calib.image_size
    if (left.shape[1], left.shape[0]) != (w, h):
        raise UsageError(f"images are {left.shape[1]}×{left.shape[0]} but the calibration "
                         f"{args.calibration} is for {w}×{h}")

    t0 = time.perf_counter()
    det_l = detect_target_vertices(left, calib.K1, calib.D1)
    if not det_l.found:
        raise NotFound(f"target not found in the left image {args.left}: "
                       f"{det_l.reason.removeprefix('not found: ')}")
    det_r = detect_target_vertices(right, calib.K2, calib.D2)
    if not det_r.found:
        raise NotFound(f"target not found in the right image {args.right}: "
                       f"{det_r.reason.removeprefix('not found: ')}")
    fix = locate_from_points(det_l.vertices_px, det_r.vertices_px, calib, target,
                             inlier_threshold_px=args.inlier_threshold,
                             vertex_noise_px=args.vertex_noise)
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    if fix is None:
        raise NotFound("target found in both images but not located: fewer than 6 vertex "
                       "pairs agree with the calibrated epipolar geometry (wrong calibration "
                       "or left/right swapped?)")
    out = {
        # The paper's measurement: the target's gravity centre relative to the aircraft.
        "target_body_m": [_json_number(v) for v in fix.target_body_m],
        "target_camera_m": [_json_number(v) for v in fix.target_camera_m],
        "centre_pairs": int(fix.centre_pairs),
    }
    if args.attitude is not None:
        # With the IMU's attitude at the exposure, as MCU2 does on board.
        R = euler_zyx_to_R(*(math.radians(a) for a in args.attitude))
        p_c = np.asarray(target.centre_m) - R @ np.asarray(fix.target_body_m)
        out["position_from_centre_m"] = [float(v) for v in p_c]
        out["attitude_deg"] = list(args.attitude)
    out |= {
        # The 6-DoF fit of the target to the vertices (the `vision.pose = "6dof"` option).
        "position_m": [float(v) for v in fix.position_m],
        "yaw_deg": math.degrees(fix.yaw_rad),
        "points_m": [[_json_number(v) for v in row] for row in fix.points_m],
        "inliers": int(fix.inliers),
        "reprojection_error_px": float(fix.reprojection_error_px),
        "fundamental_residual_px": float(fix.fundamental_residual_px),
        "vertices_left_px": det_l.vertices_px.tolist(),
        "vertices_right_px": det_r.vertices_px.tolist(),
        "frame": "body origin" if calib.R_BL is not None else "left camera centre",
        "time_ms": elapsed_ms,
    }
    print(json.dumps(out))
    return 0


# --------------------------------------------------------------------------------------------
# calibrate
# --------------------------------------------------------------------------------------------


def _attitude(text: str) -> tuple[float, float, float]:
    try:
        psi, theta, phi = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"attitude must be PSI,THETA,PHI in degrees, got {text!r}") from exc
    if not all(math.isfinite(v) and abs(v) <= 180.0 for v in (psi, theta, phi)):
        raise argparse.ArgumentTypeError(f"attitude angles must be finite, within ±180°: "
                                         f"{text!r}")
    return psi, theta, phi


def _parse_pattern(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"pattern must be COLSxROWS inner corners, e.g. 9x6, got {text!r}") from exc
    if cols < 2 or rows < 2:
        raise argparse.ArgumentTypeError("pattern needs at least 2x2 inner corners")
    return cols, rows


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Chessboard stereo calibration of a directory of pairs; writes the YAML file."""
    try:
        source = FileFrameSource.from_directory(args.pairs)
        pairs = [(cv2.cvtColor(f.left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(f.right,
                                                                          cv2.COLOR_BGR2GRAY))
                 for f in source]
    except FrameSourceError as exc:
        raise UsageError(str(exc)) from exc
    mount: StereoCalibration | None = None
    if args.mount_from:
        try:
            mount = load_calibration(args.mount_from)
        except CalibrationError as exc:
            raise UsageError(str(exc)) from exc
        if mount.R_BL is None:
            raise UsageError(f"{args.mount_from} has no camera mount (keys R_BL, T_BL)")
    try:
        calib, rms = calibrate_stereo(
            pairs, args.pattern, args.square,
            R_BL=None if mount is None else mount.R_BL,
            T_BL=None if mount is None else mount.T_BL)
    except CalibrationError as exc:
        raise NotFound(f"calibration failed: {exc}") from exc
    try:
        save_calibration(args.out, calib)
    except CalibrationError as exc:
        raise UsageError(str(exc)) from exc
    print(f"RMS reprojection error {rms:.4f} px over {len(pairs)} pair(s); "
          f"baseline {float(np.linalg.norm(calib.T)):.5f} m; wrote {args.out}")
    return 0


# --------------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Ground station of the eight-rotor stereo rig: vision, "
        "calibration, the ground PC's process.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("locate", help="locate the aircraft from one stereo pair of images",
                       formatter_class=DefaultsHelpFormatter)
    p.add_argument("--left", required=True, help="left camera image")
    p.add_argument("--right", required=True, help="right camera image")
    p.add_argument("--calibration", required=True, help="stereo calibration (OpenCV YAML)")
    p.add_argument("--target", help="TOML file with TargetGeometry fields (default: paper's)")
    inl = p.add_mutually_exclusive_group()
    inl.add_argument("--inlier-threshold", type=_positive_float, default=None,
                   help="Sampson distance (px) above which a vertex pair is rejected "
                        "(default: 3.29 x --vertex-noise)")
    inl.add_argument("--vertex-noise", type=_positive_float, default=None,
                   help="assumed noise (px) of each detected vertex coordinate; sets the "
                        "inlier threshold (default 0.6 px)")
    p.add_argument("--attitude", type=_attitude, default=None, metavar="PSI,THETA,PHI",
                   help="the aircraft's attitude at the exposure (deg, Z-Y-X, e.g. from its "
                        "IMU): also print position_from_centre_m, the paper's position (the "
                        "target centre rotated by it)")
    p.set_defaults(func=cmd_locate)

    c = sub.add_parser("calibrate", help="stereo calibration from chessboard image pairs",
                       formatter_class=DefaultsHelpFormatter)
    c.add_argument("--pairs", required=True, help="directory of left_*.png / right_*.png")
    c.add_argument("--pattern", required=True, type=_parse_pattern,
                   help="inner corners COLSxROWS, e.g. 9x6")
    c.add_argument("--square", required=True, type=_positive_float, help="square size (m)")
    c.add_argument("--out", required=True, help="calibration file to write (YAML)")
    c.add_argument("--mount-from", help="copy the camera mount R_BL, T_BL from this file")
    c.set_defaults(func=cmd_calibrate)

    r = sub.add_parser(
        "run", help="the ground PC: stereo frames in, fixes up the modem, a GCS port",
        description="Frames from the simulator (--video), two cameras or video files "
        "(--cameras) or recorded pairs (--pairs); the modem on any connection string "
        "(--modem, e.g. a serial radio /dev/ttyUSB0,57600).",
        formatter_class=DefaultsHelpFormatter)
    r.add_argument("--calibration",
                   help="stereo calibration (OpenCV YAML); without one (--video only) the "
                        "station receives, counts and records the frames of a rig that is "
                        "not a stereo pair, and locates nothing")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument("--video", metavar="HOST:PORT",
                     help="frames from the vehicle simulator's video stream (TCP)")
    src.add_argument("--cameras", metavar="LEFT,RIGHT",
                     help="frames from two cameras: indices (0,1), device paths "
                          "(/dev/video0,/dev/video2) or two video files (paced at --fps)")
    src.add_argument("--pairs", metavar="DIR",
                     help="frames from recorded pairs: left_*/right_* images or a "
                          "--record-frames recording (paced at --fps)")
    r.add_argument("--fps", type=_positive_float, default=1e6 / 55_000,
                   help="pace of --pairs and video files (the paper's cameras: 55 ms)")
    r.add_argument("--modem", metavar="CONN",
                   help="the modem, one two-way connection: a serial radio "
                        "(/dev/ttyUSB0,57600), udpout:HOST:PORT, tcp:HOST:PORT, ...")
    r.add_argument("--downlink", metavar="CONN",
                   help="telemetry in, e.g. udpin:127.0.0.1:P (with --uplink, instead of "
                        "--modem: how sitl wires it)")
    r.add_argument("--uplink", metavar="CONN", help="modem out, e.g. udpout:127.0.0.1:P")
    r.add_argument("--lockstep", action="store_true",
                   help="answer each simulator frame with DONE (sitl --mode lockstep)")
    r.add_argument("--pad-reference", metavar="FILE",
                   help="seed 003's landing: run the pad vision on the simulator's frames "
                        "with this reference (written by sitl)")
    r.add_argument("--config", help="session TOML; only its [vision], [plausibility], "
                   "[modem] and [uplink] tables are read")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE",
                   help="override one value of those sections (others are ignored)")
    r.add_argument("--out", help="directory for groundstation.json and status.json")
    r.add_argument("--duration", type=_positive_float, metavar="S",
                   help="stop after S seconds (default: at the end of the frames)")
    r.add_argument("--status", action=argparse.BooleanOptionalAction, default=None,
                   help="live status view (default: when stdout is a terminal)")
    r.add_argument("--host-delay-ms", type=float, default=0.0,
                   help="test knob: sleep this long per frame (a slow ground PC)")
    r.add_argument("--gcs", default="udpout:127.0.0.1:14550",
                   help="MAVLink router port for a GCS ('' = none)")
    r.add_argument("--record-frames", metavar="DIR",
                   help="keep every pair received, with the station's fixes, in DIR")
    r.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing: passphrase file (SHA-256, as MAVProxy) or "
                        "'hex:' + 64 digits; sign the uplink, verify the GCS's frames")
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("replay", help="run a recorded session's frames through vision again",
                       formatter_class=DefaultsHelpFormatter)
    rp.add_argument("dir", help="session directory recorded with `sitl run --record-frames`")
    rp.add_argument("--calibration", help="stereo calibration (default DIR/calibration.yaml)")
    rinl = rp.add_mutually_exclusive_group()
    rinl.add_argument("--inlier-threshold", type=_positive_float, default=None,
                      help="Sampson inlier threshold (px; default: the one recorded)")
    rinl.add_argument("--vertex-noise", type=_positive_float, default=None,
                      help="assumed vertex noise (px); sets the inlier threshold")
    rp.add_argument("--out", help="per-pair results CSV (default DIR/replay.csv)")
    rp.set_defaults(func=cmd_replay)
    return parser


def cmd_run(args: argparse.Namespace) -> int:
    """The ground-station process: validate everything, then serve until the frames end,
    `--duration` passes or a signal stops it (exit 130/143 then)."""
    from protocol.shutdown import StopRequest, die_with_parent

    stop = StopRequest()
    stop.install()
    die_with_parent()
    try:
        return _serve(args, stop)
    finally:
        stop.restore()


def _station_config(args: argparse.Namespace) -> tuple[Any, Any, Any, Any, Any, Any, Any]:
    """The station's sections of `--config`/`--set` (with `[realtime]`), its signing key and
    its calibration (UsageError naming the key or flag: exit 2, nothing started)."""
    from groundstation.config import UplinkParams, VisionParams
    from protocol.config import ConfigError, apply_overrides, build, load_toml
    from protocol.config_aliases import expand_aliases
    from protocol.link import LinkConfig, default_modem
    from protocol.plausibility import PlausibilityLimits
    from protocol.realtime_policy import RealtimeParams
    from protocol.signing import SigningKeyError, load_key_file

    try:
        table = load_toml(args.config) if args.config else {}
        mine = ("vision.", "plausibility.", "modem.", "uplink.", "realtime.")
        table = apply_overrides(table, expand_aliases([o for o in args.overrides
                                                       if o.startswith(mine)]))
        params = build(VisionParams, table.get("vision", {}), "vision")
        limits = build(PlausibilityLimits, table.get("plausibility", {}), "plausibility")
        modem_config = build(LinkConfig, table.get("modem", {}), "modem", base=default_modem())
        uplink = build(UplinkParams, table.get("uplink", {}), "uplink")
        realtime = build(RealtimeParams, table.get("realtime", {}), "realtime")
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    try:
        key = load_key_file(args.signing_key) if args.signing_key else None
    except SigningKeyError as exc:
        raise UsageError(str(exc)) from None
    calib = None
    if args.calibration is not None:
        try:
            calib = load_calibration(args.calibration)
        except CalibrationError as exc:
            raise UsageError(str(exc)) from None
    elif args.video is None:
        raise UsageError("--cameras and --pairs need --calibration (a stereo rig)")
    return params, limits, modem_config, uplink, realtime, key, calib


def _station_inputs(args: argparse.Namespace) -> tuple[tuple[str, int] | None, Path | None]:
    """The video endpoint and the output directory, every flag checked and every port probed
    before anything starts (UsageError: exit 2)."""
    from groundstation.frame_feed import camera_specs
    from protocol.transports import probe_transport

    video = None
    if args.video is not None:
        host, _, port = args.video.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise UsageError(f"--video must be HOST:PORT, not {args.video!r}")
        video = (host, int(port))
    elif args.lockstep:
        raise UsageError("--lockstep needs the simulator's frames (--video)")
    if args.cameras is not None:
        try:
            camera_specs(args.cameras)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if args.pairs is not None and not Path(args.pairs).is_dir():
        raise UsageError(f"--pairs: {args.pairs} is not a directory")
    if not (math.isfinite(args.host_delay_ms) and args.host_delay_ms >= 0):
        raise UsageError(f"--host-delay-ms must be a finite number ≥ 0, not {args.host_delay_ms}")
    if args.modem and (args.downlink or args.uplink):
        raise UsageError("--modem is one two-way connection: give it, or --downlink with "
                         "--uplink, not both")
    if not args.modem and not (args.downlink and args.uplink):
        raise UsageError("the modem is missing: --modem CONN (e.g. /dev/ttyUSB0,57600 or "
                         "udpout:HOST:PORT), or --downlink with --uplink")
    # Refuse a bad port before starting anything (malformed, in use, unknown host, no device).
    for flag, conn in (("--modem", args.modem), ("--downlink", args.downlink),
                       ("--uplink", args.uplink), ("--gcs", args.gcs)):
        if conn:
            try:
                probe_transport(conn, flag)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise UsageError(f"--out: {out} exists and is not a directory")
    return video, out


def _serve(args: argparse.Namespace, stop: Any) -> int:
    from groundstation.frame_feed import open_local_feed
    from groundstation.run_loop import host_clock_us, run_station
    from protocol.frame_port import FramePort
    from protocol.realtime_policy import apply_realtime_policy

    params, limits, modem_config, uplink, realtime, key, calib = _station_config(args)
    video, out = _station_inputs(args)
    if args.pad_reference:
        return _serve_pad(args, video, out, stop)
    feed = None
    if video is None:
        from groundstation.frame_source import FrameSourceError

        try:
            assert calib is not None
            feed = open_local_feed(args.cameras, args.pairs, calib.image_size, host_clock_us,
                                   args.fps)
        except (FrameSourceError, ValueError) as exc:
            raise UsageError(str(exc)) from None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        for stale in ("status.json", "groundstation.json"):  # a rerun starts clean
            (out / stale).unlink(missing_ok=True)
    if not args.lockstep:  # realtime: below the MCU processes (`[realtime]`)
        for w in apply_realtime_policy("ground_station", realtime).warnings:
            print(f"groundstation: WARNING: {w}", file=sys.stderr, flush=True)
    modem = FramePort.open(args.modem) if args.modem else \
        FramePort.open(args.downlink, args.uplink)
    show = args.status if args.status is not None else sys.stdout.isatty()
    live = None
    if show:
        from rich.live import Live

        from groundstation.status_view import render

        what = "simulator" if video else ("cameras" if args.cameras else "pairs")
        live = Live(render(None, f"ground station ({what})"), refresh_per_second=4)
        live.start()
    try:
        report = run_station(
            calib, params, video, modem, args.lockstep, out, gcs=args.gcs,
            host_delay_ms=args.host_delay_ms,
            record_frames=Path(args.record_frames) if args.record_frames else None,
            limits=limits, signing_key=key, local_feed=feed, stop=stop,
            duration_s=args.duration, modem_config=modem_config, uplink_params=uplink,
            live=None if live is None else (
                lambda snap: live.update(render(snap, "ground station"))))
    finally:
        if live is not None:
            live.stop()
    if report.get("frame_source_error"):
        return 1
    return stop.exit_status


def _serve_pad(args: argparse.Namespace, video: tuple[str, int] | None, out: Path | None,
               stop: Any) -> int:
    """`--pad-reference`: the landing's pad station (`groundstation.landing_run`)."""
    from groundstation.landing_run import load_pad_station, run_pad_station
    from protocol.frame_port import FramePort

    if video is None:
        raise UsageError("--pad-reference needs the simulator's frames (--video)")
    try:
        station = load_pad_station(args.pad_reference)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "groundstation.json").unlink(missing_ok=True)
    modem = FramePort.open(args.modem) if args.modem else \
        FramePort.open(args.downlink, args.uplink)
    report = run_pad_station(station, video, modem, out, stop, args.lockstep)
    return 1 if report.get("frame_source_error") else stop.exit_status


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay a recording (groundstation/replay.py); print the table, write replay.csv."""
    from groundstation.frame_record import RecordingError
    from groundstation.replay import format_report, replay_session, write_replay_csv

    try:
        report = replay_session(args.dir, args.calibration, args.inlier_threshold,
                                args.vertex_noise)
    except RecordingError as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out) if args.out else report.session_dir / "replay.csv"
    try:
        write_replay_csv(report, out)
    except OSError as exc:
        raise UsageError(f"cannot write {out}: {exc}") from None
    print(format_report(report))
    print(f"wrote {out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (never raises, never a traceback)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed its usage message
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except NotFound as exc:
        print(f"{PROG} {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 — the contract is "never a traceback"
        print(f"{PROG} {args.command}: internal error: {type(exc).__name__}: {exc}",
              file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
