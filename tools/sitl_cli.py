"""`sitl` — the emulator's command line.

    sitl run --mode inprocess --duration S --seed N --out DIR [--config FILE] [--set k=v]...
    sitl sweep --grid KEY=V1,V2,... --seeds N --duration S --out DIR   (tools/sweep.py)
    sitl margin --param KEY --range LO,HI [--bounds FIG=LIMIT,...]     (tools/margin.py)

A bad configuration (unknown key, wrong type, out-of-range value) or a bad flag exits with
status 2 and a message naming the key, and starts nothing. SIGINT (Ctrl-C) or SIGTERM ends a
session cleanly: every process of it stops, the logs and summary.json (``"ended":
"interrupted"``, the time reached) are written, one line says so, exit 130 / 143.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from protocol.cli_format import DefaultsHelpFormatter
from protocol.config import ConfigError


class ArgumentError(ValueError):
    """A bad command-line value (names the flag): exit status 2, nothing started."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    defaults = DefaultsHelpFormatter
    run = sub.add_parser("run", help="fly one session and write its directory",
                         formatter_class=defaults)
    run.add_argument("--mode", choices=["inprocess", "lockstep", "realtime"], default="inprocess",
                     help="one process on SimClock; vehicle + ground station on the vehicle's "
                          "SimClock; both on the wall clock")
    run.add_argument("--topology", choices=["vehicle_process", "per_computer"],
                     help="the vehicle's computers in one process, or the plant, MCU1, MCU2 "
                          "and the ground station as four processes on real wires (lockstep; "
                          "default: session.topology, \"vehicle_process\")")
    run.add_argument("--duration", type=float,
                     help="seconds of flight (default: session.duration_s; 30 in "
                          "configs/paper.toml)")
    run.add_argument("--seed", type=int,
                     help="random seed (default: session.seed; 7 in configs/paper.toml)")
    run.add_argument("--out", default="runs/latest", help="session directory to write")
    run.add_argument("--config", help="TOML file (default: embedded paper defaults)")
    run.add_argument("--gcs", default="udpout:127.0.0.1:14550",
                     help="GCS port of the ground station (lockstep/realtime; '' = none)")
    run.add_argument("--truth", default="",
                     help="simulator-truth port of the vehicle process (HIL_STATE_QUATERNION)")
    run.add_argument("--status", action=argparse.BooleanOptionalAction, default=None,
                     help="live status view (default: when stdout is a terminal)")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="SECTION.KEY=VALUE", help="override one config value")
    run.add_argument("--record-frames", action="store_true",
                     help="keep the stereo pairs the ground station received in DIR/frames/ "
                          "(replay: groundstation replay DIR)")
    run.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing on the uplink, for both sides: a passphrase "
                          "file (SHA-256, as MAVProxy) or 'hex:' + 64 digits")
    sub.add_parser("fuzz", add_help=False,
                   help="hostile input at a realtime session (tools/fuzz.py; sitl fuzz -h)")
    rep = sub.add_parser("report", help="print a session's figures; --plots writes PNGs",
                         formatter_class=defaults)
    rep.add_argument("dir", help="session directory")
    rep.add_argument("--plots", action="store_true", help="write timing histograms (PNG)")
    from tools import margin, sweep

    sweep.add_parser(sub)  # sitl sweep: grid × seeds on dask (tools/sweep.py)
    margin.add_parser(sub)  # sitl margin: bisect a stability margin (tools/margin.py)
    return p


def _print_tracking(s: dict, out: str) -> None:
    """The figures of a session that follows a target (seed 002's quadrotor)."""
    from tools.session_dir import written_files

    tr, ekf, r = s["tracking"], s["ekf"], s["rates_hz"]
    print(f"session {s['mode']}  seed {s['seed']}  {s['sim_time_s']:.1f} s simulated in "
          f"{s['wall_time_s']:.2f} s ({s['real_time_factor']:.1f}x real time)")
    print(f"{s['airframe']} following a {s['target']['path']} target at "
          f"{s['target']['speed_m_s']:g} m/s, estimator {s['estimator']}")
    print(f"tracking after {tr['converged_after_s']:g} s: rms horizontal "
          f"{tr['rms_horizontal_m'] * 100:.1f} cm, max {tr['max_horizontal_m_after'] * 100:.1f}"
          f" cm, rms vertical {tr['rms_vertical_m'] * 100:.1f} cm")
    if ekf["anees"] == ekf["anees"]:  # not NaN: the EKF ran
        nis = ekf["nis_mean"]
        print(f"EKF: ANEES {ekf['anees']:.2f} (9 states), mean NIS altimeter "
              f"{nis['altimeter']:.2f}, pixels {nis['pixels']:.2f}, heading {nis['heading']:.2f}")
    print(f"rates: physics {r['physics']:.1f} Hz, imu {r['imu']:.3f} Hz, control loop "
          f"{r['control_loop']:.3f} Hz, camera {r['camera']:.3f} Hz")
    print(f"written: {out}/ " + ", ".join(written_files(Path(out))))
    print(f"next: sitl report {out} --plots")


def _print_landing(s: dict, out: str) -> None:
    """The figures of a landing session (seed 003)."""
    from tools.session_dir import written_files

    L, v = s["landing"], s.get("vision", {})
    print(f"session {s['mode']}  seed {s['seed']}  {s['sim_time_s']:.1f} s simulated in "
          f"{s['wall_time_s']:.2f} s ({s['real_time_factor']:.1f}x real time)")
    td = L["touchdown"]
    where = "no touchdown" if td is None else (
        f"touchdown at {td['t_s']:.2f} s, {td['position_error_m'] * 100:.1f} cm from the pad "
        f"centre, {td['vertical_speed_m_s']:.2f} m/s down")
    print(f"landing from {L['start_offset_m']} m ({L['noise_px']:g} px noise): "
          f"{L['outcome']}; {where}")
    print(f"pad vision: {v.get('frames')} frames, {v.get('fixes')} fixes sent, pad not found "
          f"in {v.get('not_found')}; {L['filter_fixes']} fixes used on board")
    print(f"written: {out}/ " + ", ".join(written_files(Path(out))))
    print(f"next: sitl report {out}")


def _print_ozawa(s: dict, out: str) -> None:
    """The figures of a seed-001 session (one of Table 2's cases)."""
    from tools.session_dir import written_files

    o, f, r = s["outcome"], s["flight"], s["rates_hz"]
    print(f"session {s['mode']}  seed {s['seed']}  {s['sim_time_s']:.1f} s simulated in "
          f"{s['wall_time_s']:.2f} s ({s['real_time_factor']:.1f}x real time)")
    ended = "flew to the end" if f["ended"] == "completed" \
        else f"flight ENDED at {f['ended_at_s']:.3f} s: {f['ended']}"
    print(f"seed 001 {s['case']['name']}: {ended}")
    if o:
        conv = "not converged" if o["convergence_s"] is None \
            else f"converged at {o['convergence_s']:.2f} s"
        print(f"{conv} (1 cm, 0.5°); residual {o['residual_mm']:.2f} mm / "
              f"{o['residual_deg']:.3f}° and vibration σ {o['vibration_mm']:.2f} mm after "
              f"{o['t_tail_s']:.1f} s; overshoot {o['overshoot_mm']:.0f} mm, max tilt "
              f"{o['max_tilt_deg']:.0f}°")
    print(f"rates: physics {r['physics']:.1f} Hz, imu {r['imu']:.3f} Hz, law "
          f"{r['ibvs_law']:.3f} Hz, camera {r['camera']:.3f} Hz")
    print(f"written: {out}/ " + ", ".join(written_files(Path(out))))
    print(f"next: sitl report {out} --plots")


def _print_summary(s: dict, out: str) -> None:
    from tools.hover_figures import hover_note
    from tools.session_dir import written_files

    if "tracking" in s:
        _print_tracking(s, out)
        return
    if "landing" in s:
        _print_landing(s, out)
        return
    if "outcome" in s:
        _print_ozawa(s, out)
        return
    h = s["hover"]
    r = s["rates_hz"]
    settle = "never" if h["settle_time_s"] is None else f"{h['settle_time_s']:.2f} s"
    print(f"session {s['mode']}  seed {s['seed']}  {s['sim_time_s']:.1f} s simulated in "
          f"{s['wall_time_s']:.2f} s ({s['real_time_factor']:.1f}x real time)")
    print(f"position source: {s['position_source']}"
          + ("  (IDEAL SENSOR: truth + noise, not vision)"
             if s["position_source"] == "ideal" else ""))
    print(f"hover about {s['setpoint_m']} m: settle {settle}, rms_xy {h['rms_xy_m']*1000:.1f} mm,"
          f" rms_z {h['rms_z_m']*1000:.1f} mm, max tilt {h['max_tilt_deg']:.2f} deg")
    if note := hover_note(h):
        print(f"  ({note})")
    print("final position: [" + ", ".join(f"{v:.3f}" for v in h["final_position_m"]) + "] m")
    att = s.get("attitude_error_deg")
    if att and att["psi"]["rms"] is not None:
        print("attitude estimate error (MCU1 vs truth): rms " + "/".join(
            f"{att[a]['rms']:.2f}" for a in ("psi", "theta", "phi")) + " deg, max " + "/".join(
            f"{att[a]['max']:.2f}" for a in ("psi", "theta", "phi")) + " deg (psi/theta/phi)")
    print(f"rates: physics {r['physics']:.1f} Hz, imu {r['imu']:.3f} Hz, attitude loop "
          f"{r['attitude_loop']:.3f} Hz, lateral loop {r['lateral_loop']:.3f} Hz")
    print(f"written: {out}/ " + ", ".join(written_files(Path(out))))
    print(f"next: sitl report {out} --plots")


def cmd_run(args: argparse.Namespace) -> int:
    from protocol.shutdown import StopRequest

    stop = StopRequest()
    stop.install()  # SIGINT/SIGTERM: end the session cleanly (protocol/shutdown.py)
    try:
        return _run(args, stop)
    finally:
        stop.restore()


def _check_kind_flags(cfg: Any, args: argparse.Namespace) -> None:
    """Flags the configured kind cannot honour (ArgumentError: exit 2, nothing started)."""
    if args.truth:
        from firmware_sim.kinds import vehicle_kind

        if not vehicle_kind(cfg.vehicle.kind).truth_port:
            raise ArgumentError(f"--truth: a {cfg.vehicle.kind} has no simulator-truth port")
    if args.signing_key and cfg.vehicle.kind == "landing":
        raise ArgumentError("--signing-key: the landing's program reads LANDING_TARGET "
                            "unsigned; not for vehicle.kind = \"landing\"")


def _run_per_computer(args: argparse.Namespace, cfg: Any, overrides: list[str],
                      stop: Any) -> int:
    """`session.topology = "per_computer"`: four processes in lockstep (tools/per_computer.py)."""
    from tools.per_computer import check_per_computer, run_per_computer
    from tools.two_process import SessionFailed

    try:
        check_per_computer(cfg, args.mode)
    except ValueError as e:
        raise ConfigError("session.topology", str(e)) from None
    if args.truth or args.record_frames:
        raise ArgumentError("--truth/--record-frames: not in a per_computer session yet")
    try:
        s = run_per_computer(Path(args.out), args.config, overrides, gcs=args.gcs,
                             signing_key=args.signing_key or "", mode=args.mode, stop=stop)
    except SessionFailed as e:
        print(f"sitl: session failed: {e}", file=sys.stderr)
        return 1
    if s.get("ended") == "interrupted":
        print(f"sitl: per_computer session interrupted ({s.get('interrupted_by')}) at "
              f"{s.get('sim_time_s') or 0.0:.1f} s; {args.out}/ holds it", file=sys.stderr)
        return stop.exit_status
    h = s.get("hover") or {}
    print(f"session {args.mode} per_computer  seed {s['seed']}  {s['sim_time_s']:.1f} s "
          f"simulated, {s['sync']['grants']} grants; hover rms_xy "
          f"{(h.get('rms_xy_m') or 0) * 1000:.1f} mm; {args.out}/ (truth.csv, modem.tlog, "
          "<computer>.log)")
    return 0


def _run(args: argparse.Namespace, stop: Any) -> int:
    from tools.config import load_config
    from tools.session_dir import clear_session_dir

    overrides = list(args.overrides)
    if args.topology is not None:
        overrides.append(f"session.topology={args.topology}")
    if args.duration is not None:
        overrides.append(f"session.duration_s={args.duration}")
    if args.seed is not None:
        overrides.append(f"session.seed={args.seed}")
    cfg = load_config(args.config, overrides)  # validate here: exit 2 before starting anything
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"--out: {out} exists and is not a directory")
    _check_kind_flags(cfg, args)
    if args.mode != "inprocess":  # the children open these: refuse a bad one first
        from protocol.transports import probe_transport

        for flag, conn in (("--gcs", args.gcs), ("--truth", args.truth)):
            if conn:
                try:
                    probe_transport(conn, flag)
                except ValueError as e:
                    raise ArgumentError(str(e)) from None
    if args.record_frames and not cfg.video_streams:
        raise ConfigError("session.position_source",
                          "--record-frames needs the cameras (session.position_source = "
                          "\"stereo\" or camera.video = \"on\")")
    key = None
    if args.signing_key:
        from protocol.signing import SigningKeyError, load_key_file

        try:
            key = load_key_file(args.signing_key)  # check it here: exit 2, start nothing
        except SigningKeyError as e:
            print(f"sitl: {e}", file=sys.stderr)
            return 2
    else:
        print("sitl: warning: MAVLink signing is OFF (--signing-key FILE to turn it on)",
              file=sys.stderr)
    if cfg.session.topology == "per_computer":
        return _run_per_computer(args, cfg, overrides, stop)
    if args.mode == "inprocess":
        from tools.session import InProcessSession  # the whole vehicle: not for a supervisor

        out.mkdir(parents=True, exist_ok=True)
        clear_session_dir(out)  # a rerun into the same directory starts clean
        summary = InProcessSession(cfg, args.out, record_frames=args.record_frames,
                                   signing_key=key).run(stop)
    else:
        from tools.two_process import SessionFailed, run_two_process

        if cfg.session.position_source == "ideal":
            raise ConfigError("session.position_source",
                              f"{args.mode} sessions need the stereo ground station")
        try:
            show = args.status if args.status is not None else sys.stdout.isatty()
            summary = run_two_process(args.mode, Path(args.out), args.config, overrides,
                                      gcs=args.gcs, show_status=show, truth=args.truth,
                                      duration_s=cfg.session.duration_s,
                                      station_args=["--record-frames",
                                                    str(Path(args.out) / "frames")]
                                      if args.record_frames else None,
                                      signing_key=args.signing_key or "", stop=stop)
        except SessionFailed as e:
            print(f"sitl: session failed: {e}", file=sys.stderr)
            return 1
    if summary.get("ended") == "interrupted":
        print(f"sitl: {args.mode} session interrupted ({summary.get('interrupted_by')}) at "
              f"{summary.get('sim_time_s') or 0.0:.1f} s of {cfg.session.duration_s:g} s; "
              f"{args.out}/ holds it (sitl report {args.out})", file=sys.stderr)
        if stop.requested:
            return stop.exit_status
        from protocol.shutdown import exit_status

        return exit_status(signal.SIGTERM)  # a child was stopped by a signal of its own
    _print_summary(summary, args.out)
    return 0


def main(argv: list[str] | None = None) -> int:
    raw = sys.argv[1:] if argv is None else list(argv)
    if raw[:1] == ["fuzz"]:  # its own flags, see tools/fuzz.py
        from tools.fuzz import main as fuzz_main

        return fuzz_main(raw[1:])
    args = _parser().parse_args(argv)
    got: list[int] = []
    if args.command != "run":  # `run` stops its session cleanly itself (cmd_run)

        def interrupt(signum: int, frame: object) -> None:
            got.append(signum)
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, interrupt)
    try:
        return _dispatch(args)
    except KeyboardInterrupt:  # Ctrl-C / SIGTERM outside a session (sweep, margin, report)
        print(f"sitl {args.command}: interrupted", file=sys.stderr)
        return 128 + (got[0] if got else signal.SIGINT)


def _dispatch(args: argparse.Namespace) -> int:
    try:
        if args.command == "run":
            return cmd_run(args)
        if args.command == "sweep":
            from tools.sweep import cmd_sweep

            return cmd_sweep(args)
        if args.command == "margin":
            from tools.margin import cmd_margin

            return cmd_margin(args)
        if args.command == "report":
            from tools.report import ReportError, report

            try:
                report(Path(args.dir), args.plots)
            except ReportError as e:
                print(f"sitl report: {e}", file=sys.stderr)
                return 2
            return 0
    except (ConfigError, ArgumentError) as e:
        print(f"sitl: {e}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    sys.exit(main())
