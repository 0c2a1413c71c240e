"""A realtime two-process session whose ground station can be killed and started again.

`sitl run --mode realtime` (tools/two_process.py) supervises both processes and ends the
session when either dies — right for a session, wrong for testing what the *vehicle* does
when its ground station goes away. `SplitSession` starts the vehicle process on its own
loopback ports (the same commands run_two_process uses) and lets the caller start, kill and
restart ground-station processes against it while the vehicle keeps flying: the vehicle's
camera process re-accepts a new video connection (firmware_sim/render_worker.py), its radio
answers whichever address the uplink comes from, and the downlink port stays the same, so a
new station on the same ports is simply the next peer. Each station logs to
`DIR/groundstation-<n>.log`. Waits are on conditions with timeouts, never fixed sleeps.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from tools.two_process import SessionFailed, free_port, rig_calibration


def wait_for(cond: Callable[[], bool], timeout_s: float, what: str,
             poll_s: float = 0.05) -> None:
    """Poll `cond` until it holds; SessionFailed naming `what` after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise SessionFailed(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(poll_s)


class SplitSession:
    """One realtime vehicle process and a succession of ground-station processes."""

    def __init__(self, out: Path, overrides: list[str], gcs: str = "") -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        for stale in ("summary.json", "groundstation.json", "status.json"):
            (out / stale).unlink(missing_ok=True)
        self.overrides = list(overrides)
        self.gcs = gcs
        self.p_radio = free_port(socket.SOCK_DGRAM)
        self.p_ground = free_port(socket.SOCK_DGRAM)
        self.p_video = free_port(socket.SOCK_STREAM)
        self.calib_args = rig_calibration(out, None, self.overrides)
        self.vehicle: subprocess.Popen | None = None
        self.stations: list[subprocess.Popen] = []
        self._logs: list = []

    def _log(self, name: str):  # noqa: ANN202 - a text file
        f = open(self.out / f"{name}.log", "w", encoding="utf-8")
        self._logs.append(f)
        return f

    def start_vehicle(self) -> None:
        """Start `firmware-sim --mode realtime` (it waits for a station's video connection)."""
        cmd = [sys.executable, "-m", "firmware_sim.cli", "--mode", "realtime",
               "--radio", f"udpin:127.0.0.1:{self.p_radio}",
               "--ground", f"udpout:127.0.0.1:{self.p_ground}",
               "--video-port", str(self.p_video), "--out", str(self.out)] + \
            [a for o in self.overrides for a in ("--set", o)]
        log = self._log("vehicle")
        self.vehicle = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)

    def start_station(self) -> subprocess.Popen:
        """Start a new `groundstation run` on the session's ports."""
        (self.out / "status.json").unlink(missing_ok=True)
        cmd = [sys.executable, "-m", "groundstation.cli", "run", *self.calib_args,
               "--video", f"127.0.0.1:{self.p_video}",
               "--downlink", f"udpin:127.0.0.1:{self.p_ground}",
               "--uplink", f"udpout:127.0.0.1:{self.p_radio}", "--out", str(self.out),
               "--gcs", self.gcs]
        log = self._log(f"groundstation-{len(self.stations) + 1}")
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        self.stations.append(p)
        return p

    def station_status(self) -> dict | None:
        """The current station's status.json (written every 0.5 s), or None."""
        try:
            return json.loads((self.out / "status.json").read_text())
        except (OSError, ValueError):
            return None

    def kill_station(self) -> int:
        """SIGKILL the current station (no goodbye); returns the host monotonic µs."""
        p = self.stations[-1]
        t = time.monotonic_ns() // 1000
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        return t

    def check_vehicle_alive(self) -> None:
        """SessionFailed if the vehicle process has exited."""
        assert self.vehicle is not None
        if self.vehicle.poll() is not None:
            raise SessionFailed(f"the vehicle process exited with status "
                                f"{self.vehicle.returncode} (see {self.out / 'vehicle.log'})")

    def wait(self, timeout_s: float) -> dict:
        """Wait for the vehicle to end the session and the last station to stop; summary."""
        assert self.vehicle is not None
        try:
            code = self.vehicle.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise SessionFailed(f"the vehicle did not finish within {timeout_s:.0f} s") \
                from None
        if code != 0:
            raise SessionFailed(f"the vehicle process exited with status {code} "
                                f"(see {self.out / 'vehicle.log'})")
        if self.stations and self.stations[-1].poll() is None:
            try:
                self.stations[-1].wait(timeout=30)
            except subprocess.TimeoutExpired:
                raise SessionFailed("the ground station did not stop after the vehicle "
                                    "ended the session") from None
        return json.loads((self.out / "summary.json").read_text())

    def close(self) -> None:
        """Stop whatever still runs (by pid) and close the logs."""
        for p in [*self.stations, *([self.vehicle] if self.vehicle else [])]:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=5)
        for f in self._logs:
            f.close()
