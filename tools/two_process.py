"""`sitl run --mode lockstep|realtime`: start, supervise and collect a two-process session.

Starts the ground station (`groundstation run`) and the vehicle (`firmware-sim`) as separate
processes on loopback ports — MAVLink over UDP for the modem, TCP for the video link — with
each process's output in `DIR/<name>.log`. A child that exits non-zero ends the session: the
other is stopped and the exit status says which one failed. The vehicle writes
`summary.json`, `truth.csv` and `modem.tlog`; the station `groundstation.json`, merged here
into the summary's `vision` block. SIGINT/SIGTERM end the session cleanly (see
`run_two_process`).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from groundstation.vision.calibration import save_calibration
from protocol.shutdown import StopRequest, exit_status, supervised_env
from tools.session_dir import clear_session_dir

#: Exit statuses of a child that ended cleanly on SIGINT / SIGTERM.
INTERRUPTED = (exit_status(signal.SIGINT), exit_status(signal.SIGTERM))
#: How long the children get to end their sides after a stop (then they are killed).
STOP_GRACE_S = 20.0


class SessionFailed(RuntimeError):
    """A child process of the session failed."""


def rig_calibration(out: Path, config: str | None, overrides: list[str]) -> list[str]:
    """Write DIR/calibration.yaml for the configured camera rig (a stereo pair's exact
    calibration, what the station loads); the station's `--calibration` arguments (none for
    a rig that is not a stereo pair: the station then records its frames, locates nothing).
    """
    from firmware_sim.vehicle.camera_rig import PAPER_STEREO, build_rig
    from firmware_sim.vehicle.stereo_rig import StereoRig
    from protocol.config import ConfigError
    from tools.config import load_config

    try:
        cfg = load_config(config, overrides)
    except ConfigError:  # the children say what is wrong with it, naming the key
        cfg = None
    if cfg is not None and not cfg.video_streams:
        return []  # no frames reach the station (seed 002's camera is processed on board)
    rig = build_rig(cfg.cameras if cfg is not None else PAPER_STEREO)
    if not isinstance(rig, StereoRig):
        return []
    save_calibration(out / "calibration.yaml", rig.calibration())
    return ["--calibration", str(out / "calibration.yaml")]


def free_port(kind: int) -> int:
    """An ephemeral loopback port (the OS's choice; released for the child to bind)."""
    return free_ports([kind])[0]


def free_ports(kinds: list[int]) -> list[int]:
    """Distinct ephemeral loopback ports, one per socket kind: every socket stays bound until
    all are chosen (one at a time, the OS may hand the same port out twice — the session's
    two children then collide with "Address already in use"), then all are released for the
    children to bind."""
    socks = []
    try:
        for kind in kinds:
            s = socket.socket(socket.AF_INET, kind)
            socks.append(s)
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def run_two_process(mode: str, out: Path, config: str | None, overrides: list[str],
                    timeout_s: float = 3600.0, gcs: str = "udpout:127.0.0.1:14550",
                    show_status: bool = False, duration_s: float = 0.0,
                    station_args: list[str] | None = None, truth: str = "",
                    signing_key: str = "", ports: dict[str, int] | None = None,
                    stop: StopRequest | None = None) -> dict:
    """Run one session; returns the merged summary; raises SessionFailed naming the child.

    `signing_key`: a key file (protocol/signing.py) given to both processes: the station
    signs its uplink, the vehicle refuses what is not signed with it. The summary's
    ``rejected``/``ingress`` blocks merge both sides' ledgers (protocol/rejections.py).
    `ports`, if given, is filled with the loopback ports chosen ("radio": the vehicle's
    modem uplink, "ground": the station's downlink, "video") — for `tools/fuzz.py`.

    `stop` (SIGINT/SIGTERM to `sitl`, `protocol.shutdown`): both children are given the
    signal, each ends its side cleanly (logs flushed, its summary written), and the merged
    summary says ``"ended": "interrupted"`` with the time reached. A child that ends by a
    signal sent to it alone (exit 130/143) interrupts the session the same way. The children
    run in process groups of their own (a Ctrl-C reaches `sitl`, which tells them in order)
    and stop by themselves if `sitl` dies, even by SIGKILL.
    """
    stop = stop or StopRequest()
    out.mkdir(parents=True, exist_ok=True)
    clear_session_dir(out)  # a rerun into the same directory starts clean
    gs_cmd, veh_cmd = _commands(mode, out, config, overrides, gcs, station_args, truth,
                                signing_key, ports)
    logs = {name: open(out / f"{name}.log", "w", encoding="utf-8")
            for name in ("vehicle", "groundstation")}
    procs: dict[str, subprocess.Popen] = {}
    live = _live_view(mode, duration_s) if show_status else None
    try:
        # Unbuffered child output: DIR/<name>.log holds every line at once, also after a kill.
        env = supervised_env({**os.environ, "PYTHONUNBUFFERED": "1"})
        for name, cmd in (("vehicle", veh_cmd), ("groundstation", gs_cmd)):
            procs[name] = subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT,
                                           env=env, process_group=0)
        failure, interrupted_by = _supervise(procs, stop, timeout_s, out, live, mode,
                                             duration_s)
    finally:
        if live is not None:
            live.stop()
        _end_children(procs)
        for f in logs.values():
            f.close()
    if failure is not None:
        raise SessionFailed(failure)
    summary = _merge(out, mode)
    if interrupted_by is not None:
        summary["ended"] = "interrupted"
        summary["interrupted_by"] = interrupted_by
    with open(out / "summary.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
    return summary


def _commands(mode: str, out: Path, config: str | None, overrides: list[str], gcs: str,
              station_args: list[str] | None, truth: str, signing_key: str,
              ports: dict[str, int] | None) -> tuple[list[str], list[str]]:
    """The station's and the vehicle's command lines, on fresh loopback ports."""
    # The station's radio sends from a fixed port: the vehicle's radio is paired with it
    # (another sender on the radio port is another transmitter on the channel).
    p_radio, p_ground, p_station_radio, p_video = free_ports(
        [socket.SOCK_DGRAM, socket.SOCK_DGRAM, socket.SOCK_DGRAM, socket.SOCK_STREAM])
    if ports is not None:
        ports.update(radio=p_radio, ground=p_ground)
    calib_args = rig_calibration(out, config, overrides)
    from tools.landing_ground import pad_reference_args

    calib_args += pad_reference_args(out, config, overrides)  # seed 003's landing
    common = (["--config", config] if config else []) + \
        [a for o in overrides for a in ("--set", o)]
    py = sys.executable
    gs_cmd = [py, "-m", "groundstation.cli", "run", *calib_args,
              "--video", f"127.0.0.1:{p_video}", "--downlink", f"udpin:127.0.0.1:{p_ground}",
              "--uplink", f"udpout:127.0.0.1:{p_radio}?bind=127.0.0.1:{p_station_radio}",
              "--out", str(out), "--gcs", gcs, "--no-status"] + \
        (["--lockstep"] if mode == "lockstep" else []) + common + list(station_args or [])
    veh_cmd = [py, "-m", "firmware_sim.cli", "--mode", mode,
               "--radio", f"udpin:127.0.0.1:{p_radio}",
               "--radio-peer", f"127.0.0.1:{p_station_radio}",
               "--ground", f"udpout:127.0.0.1:{p_ground}", "--video-port", str(p_video),
               "--out", str(out), "--truth", truth] + common
    if signing_key:
        gs_cmd += ["--signing-key", str(signing_key)]
        veh_cmd += ["--signing-key", str(signing_key)]
    return gs_cmd, veh_cmd


def _live_view(mode: str, duration_s: float) -> Any:
    """The rich live status view, started."""
    from rich.live import Live

    from groundstation.status_view import render

    live = Live(render(None, mode, duration_s), refresh_per_second=4)
    live.start()
    return live


def _supervise(procs: dict[str, subprocess.Popen], stop: StopRequest, timeout_s: float,
               out: Path, live: Any, mode: str,
               duration_s: float) -> tuple[str | None, str | None]:
    """Watch the children until both have ended (or one failed, or time ran out); returns
    (why the session failed, who interrupted it) — either None."""
    interrupted_by: str | None = None
    deadline = time.monotonic() + timeout_s
    told = False
    while True:
        if stop.requested and not told:
            told = True
            interrupted_by = stop.reason
            _signal_all(procs, stop.signum or signal.SIGTERM)
            deadline = min(deadline, time.monotonic() + STOP_GRACE_S)
        codes = {n: p.poll() for n, p in procs.items()}
        signalled = [n for n, c in codes.items() if c in INTERRUPTED or (
            told and c is not None and c < 0)]
        failed = [n for n, c in codes.items() if c not in (None, 0) and n not in signalled]
        if failed and not told:
            n = failed[0]
            return (f"the {n} process exited with status {codes[n]} "
                    f"(see {out / (n + '.log')})"), interrupted_by
        if signalled and not told:  # someone stopped one child: stop the session
            n = signalled[0]
            told = True
            interrupted_by = f"the {n} process was interrupted (exit {codes[n]})"
            _signal_all(procs, signal.SIGTERM)
            deadline = min(deadline, time.monotonic() + STOP_GRACE_S)
        if all(c is not None for c in codes.values()):
            return None, interrupted_by
        if codes["vehicle"] == 0 and not told:
            try:
                procs["groundstation"].wait(timeout=30)
            except subprocess.TimeoutExpired:
                return ("the groundstation process did not stop after the vehicle ended "
                        "the session"), interrupted_by
            continue
        if time.monotonic() > deadline:
            return (None if told else f"session exceeded {timeout_s:.0f} s"), interrupted_by
        if live is not None:
            from groundstation.status_view import read_status, render

            live.update(render(read_status(out / "status.json"), mode, duration_s))
        time.sleep(0.05)


def _end_children(procs: dict[str, subprocess.Popen]) -> None:
    """Terminate (then kill) whatever child is still running."""
    for p in procs.values():
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)


def _signal_all(procs: dict[str, subprocess.Popen], signum: int) -> None:
    """Pass a stop signal on to every child still running (each ends its side cleanly)."""
    for p in procs.values():
        if p.poll() is None:
            try:
                p.send_signal(signum)
            except ProcessLookupError:
                pass


def _merge(out: Path, mode: str) -> dict:
    """The vehicle's summary.json with the station's report merged in (and its clock in
    timing.json); a stub that says so when the vehicle wrote none (stopped during start-up)."""
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        from tools.logs import last_truth_time_s

        summary = {"mode": mode, "incomplete": True, "ended": "interrupted",
                   "sim_time_s": last_truth_time_s(out / "truth.csv")}
    gs_file = out / "groundstation.json"
    if not gs_file.exists():
        return summary
    gs = json.loads(gs_file.read_text())
    if summary.get("incomplete"):
        summary["groundstation"] = gs
        return summary
    from tools.session import merge_station

    merge_station(summary, gs)
    if "landing" in summary and "vision" in gs:  # the pad station's figures
        summary["vision"] = gs["vision"]
    summary["groundstation"] = gs
    ts = gs.get("timesync", {})
    timing_file = out / "timing.json"
    if timing_file.exists():
        timing = json.loads(timing_file.read_text())
        ground = {"clock": "host monotonic" if mode == "realtime" else "session (lockstep)",
                  "timesync": ts}
        epoch = summary.get("wall_clock_epoch_monotonic_us")
        if epoch is not None and ts.get("samples"):
            mcu2_offset = timing["computers"].get("mcu2", {}).get("configured_offset_us", 0)
            true = mcu2_offset - epoch  # MCU2 clock − ground PC clock
            ground["true_offset_us"] = true
            ground["timesync_error_us"] = ts["offset_us_median"] - true
        timing["computers"]["ground_pc"] = ground
        timing.setdefault("modem", {})["up"] = gs.get("uplink")
        timing_file.write_text(json.dumps(timing, indent=2) + "\n")
    return summary
