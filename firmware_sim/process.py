"""The vehicle process (`firmware-sim`): `VehicleSim` behind real sockets.

- Modem: MAVLink 2 datagrams over UDP (uplink received on `--radio`, downlink sent to
  `--ground`), through the modem link model inside MCU2's radio.
- Video: stereo frames on a TCP stream (`protocol.video_link`) the ground station connects to.

Two clocks:
- `lockstep`: the vehicle owns simulated time (`SimClock`). At each frame's modelled arrival
  it sends the frame, then waits for the ground station's DONE record and exactly the
  datagrams it announced; they enter the modem model at arrival + the modelled processing
  time. So the flight, and the vehicle-side modem tlog, are the same bit for bit as in-process,
  however slow or paused the host or the ground station is.
- `realtime`: `WallClock`; frames go out as they arrive, uplink datagrams are read by a 1 kHz
  radio task and enter the modem model when they are received.
"""

from __future__ import annotations

import json
import select
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.vehicle_sim import VehicleSim
from protocol.clock import SimClock, WallClock, s_to_us
from protocol.scheduler import PRIO_DELIVERY, Scheduler
from protocol.stereo_calibration import StereoCalibration
from protocol.transports import open_transport
from protocol.video_link import encode_end, encode_frame, read_record

LOCKSTEP_TIMEOUT_S = 60.0


class LockstepError(RuntimeError):
    """The ground station did not answer a frame in lockstep."""


class VehicleProcess:
    """Runs one session of the vehicle side against a ground station on sockets."""

    def __init__(self, cfg: Any, mode: str, out: Path, radio: str, ground: str,
                 video_port_listener: socket.socket, truth: str = "") -> None:
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, not {mode!r}")
        self.cfg = cfg
        self.mode = mode
        self.out = out
        self.clock = SimClock() if mode == "lockstep" else WallClock(autostart=False)
        self.sched = Scheduler(self.clock)
        self.rx = open_transport(radio)
        self.tx = open_transport(ground)
        self.listener = video_port_listener
        self.video: socket.socket | None = None
        self.seq = 0
        self.frames_sent = 0
        self.truth_tx = open_transport(truth) if truth else None
        self.vehicle = VehicleSim(cfg, self.sched, out, frame_sink=self._frame,
                                  downlink_sink=self._downlink,
                                  truth_sink=self.truth_tx.write if self.truth_tx else None)
        if mode == "realtime":
            self.sched.add_periodic("radio_poll", 1000, self._poll_radio,
                                    priority=PRIO_DELIVERY, record=False)

    def calibration(self) -> StereoCalibration | None:
        return self.vehicle.rig.calibration() if self.vehicle.position_source == "stereo" \
            else None

    # -- sockets ---------------------------------------------------------------------------
    def accept_ground_station(self, timeout_s: float = 30.0) -> None:
        self.listener.settimeout(timeout_s)
        conn, _ = self.listener.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(LOCKSTEP_TIMEOUT_S)
        self.video = conn

    def _downlink(self, t_us: int, frame: bytes) -> None:
        self.tx.write(frame)

    def _poll_radio(self, t_us: int) -> None:
        while (d := self.rx.read_datagram()) is not None:  # type: ignore[attr-defined]
            self.vehicle.radio_receive(self.clock.now_us(), d)

    def _frame(self, exposure_us: int, arrival_us: int, left: np.ndarray,
               right: np.ndarray) -> None:
        assert self.video is not None
        self.seq += 1
        self.video.sendall(encode_frame(self.seq, exposure_us, arrival_us, left, right))
        self.frames_sent += 1
        if self.mode != "lockstep":
            return
        # Lockstep: simulated time stands still until the station has answered this frame.
        while True:
            rec = read_record(self.video)
            if isinstance(rec, tuple) and rec[0] == self.seq:
                n = rec[1]
                break
            raise LockstepError(f"expected DONE for frame {self.seq}, got {rec!r}")
        send_at = arrival_us + int(round(self.cfg.vision.processing_ms * 1000))
        deadline = time.monotonic() + LOCKSTEP_TIMEOUT_S
        got = 0
        while got < n:
            d = self.rx.read_datagram()  # type: ignore[attr-defined]
            if d is None:
                left_s = deadline - time.monotonic()
                if left_s <= 0:
                    raise LockstepError(f"frame {self.seq}: {got} of {n} datagrams arrived")
                select.select([self.rx], [], [], min(left_s, 0.5))
                continue
            self.vehicle.radio_receive(send_at, d)
            got += 1


def run_vehicle(cfg: Any, mode: str, out: Path, radio: str, ground: str,
                video_listener: socket.socket, summary_fn: Any,
                timing_fn: Any = None, truth: str = "") -> dict:
    """Accept the station, fly the session, write summary.json; return it."""
    vp = VehicleProcess(cfg, mode, out, radio, ground, video_listener, truth)
    if vp.vehicle.position_source == "stereo":
        vp.accept_ground_station()
    if isinstance(vp.clock, WallClock):
        vp.clock.restart()  # session time 0 = now, not when the tasks were tabled
    wall0 = time.perf_counter()
    try:
        vp.sched.run_until(s_to_us(cfg.session.duration_s))
    finally:
        if vp.video is not None:
            try:
                vp.video.sendall(encode_end())
            except OSError:
                pass
            vp.video.close()
        vp.vehicle.close()
    summary = summary_fn(mode, cfg, vp.vehicle, vp.sched, time.perf_counter() - wall0)
    summary["frames_sent"] = vp.frames_sent
    if isinstance(vp.clock, WallClock):
        # Where session time 0 sits on the host's monotonic clock: lets the supervisor check
        # the offset the ground station measures by TIMESYNC against the true one.
        summary["wall_clock_epoch_monotonic_us"] = vp.clock.epoch_monotonic_us
    if timing_fn is not None:
        timing_fn(out, mode, cfg, vp.vehicle, vp.sched)
    with open(out / "summary.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
    print(f"vehicle: {mode} session done, {summary['sim_time_s']:.1f} s simulated",
          file=sys.stderr, flush=True)
    return summary
