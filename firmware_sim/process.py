"""The vehicle process (`firmware-sim`): `VehicleSim` behind real sockets.

- Modem: MAVLink 2 datagrams over UDP (uplink received on `--radio`, downlink sent to
  `--ground`), through the modem link model inside MCU2's radio.
- Video: stereo frames on a TCP stream (`protocol.video_link`) the ground station connects to.

Two clocks:
- `lockstep`: the vehicle owns simulated time (`SimClock`). At each frame's modelled arrival
  it sends the frame, then waits for the ground station's DONE record and exactly the
  datagrams it announced; each enters the modem model at the start time the station's modem
  sender gave it (arrival + the modelled processing time, or later if the wire was busy). At
  the DONE's `next_us` (the sender still holds frames) the vehicle sends a TICK with the
  session time and takes the DONE that answers it the same way. So the flight, and the
  vehicle-side modem tlog, are the same bit for bit as in-process, however slow or paused
  the host or the ground station is.
- `realtime`: `WallClock`; frames go out as they arrive, uplink datagrams enter the modem
  model when they are received (the scheduler waits on the radio's socket).

The radio is paired with the ground station's radio: `radio_peer` (HOST:PORT, the source of
the station's uplink datagrams) tells its datagrams from those of any other transmitter on
the channel, which have their own airtime and buffer (`VehicleSim.radio_receive`).
"""

from __future__ import annotations

import select
import socket
import sys
import time
from pathlib import Path

import numpy as np

from firmware_sim.render_worker import RenderProcess
from firmware_sim.summary import vehicle_summary, write_summary, write_timing
from firmware_sim.vehicle_config import VehicleConfig
from firmware_sim.vehicle_sim import build_vehicle
from protocol.clock import SimClock, WallClock, s_to_us
from protocol.frame_port import FramePort
from protocol.modem_sender import WakeTimer
from protocol.realtime_policy import TimedProcess
from protocol.scheduler import PRIO_LOG, Scheduler
from protocol.shutdown import StopRequest
from protocol.transports import open_transport
from protocol.video_link import Done, encode_end, encode_frame, encode_tick, read_record

LOCKSTEP_TIMEOUT_S = 60.0
#: Lockstep with a vehicle that sends no frames (seed 002's quadrotor processes its camera on
#: board): a TICK this often hands the station the time, so what a GCS sends rides up the
#: modem within this much session time, as it would ride with the next frame.
SYNC_PERIOD_US = 50_000


class LockstepError(RuntimeError):
    """The ground station did not answer a frame in lockstep."""


class VehicleProcess:
    """Runs one session of the vehicle side against a ground station on sockets."""

    def __init__(self, cfg: VehicleConfig, mode: str, out: Path, radio: str, ground: str,
                 video_port_listener: socket.socket | None, truth: str = "",
                 signing_key: bytes | None = None, radio_peer: str = "") -> None:
        """`radio_peer`: HOST:PORT the paired ground radio (the station) sends from; ""
        takes every sender as the paired one (so does a byte-stream radio: one link)."""
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, not {mode!r}")
        self.cfg = cfg
        self.mode = mode
        self.out = out
        self.clock = SimClock() if mode == "lockstep" else WallClock(autostart=False)
        self.sched = Scheduler(self.clock)
        # The modem: UDP datagrams as sitl wires it (`ground` the downlink's address), or one
        # two-way connection — a serial radio's byte stream is cut into frames (FramePort).
        self.port = FramePort.open(radio, ground)
        self.rx = self.port.rx
        if mode == "lockstep" and not self.port.is_datagram:
            raise ValueError("--radio: lockstep needs a datagram (UDP) modem: it counts the "
                             "station's datagrams per frame")
        self.listener = video_port_listener
        self.video: socket.socket | None = None
        self.seq = 0
        self.frames_sent = 0
        self.truth_tx = open_transport(truth) if truth else None
        self.vehicle = build_vehicle(cfg, self.sched, out, frame_sink=self._frame,
                                     downlink_sink=self._downlink,
                                     truth_sink=self.truth_tx.write if self.truth_tx else None,
                                     signing_key=signing_key)
        if mode == "realtime":
            # The radio's input is taken the moment it arrives: the scheduler waits on the
            # socket between deadlines (Scheduler.io_wait) instead of a polling task.
            self.sched.io_wait = self._wait_radio
        self.camera: RenderProcess | None = None
        # Realtime: MCU1 and MCU2 share this process — the "vehicle" role of `[realtime]`
        # (started in `_connect`; what it got goes into timing.json).
        self.policy = TimedProcess("vehicle", cfg.realtime, log_name="vehicle")
        self.radio_peer = _host_port(radio_peer) if radio_peer else None
        # Lockstep: the station's modem sender wants the time again at this session µs.
        self._uplink_wake = WakeTimer(self.sched, self._uplink_tick)
        if mode == "lockstep" and not cfg.video_streams and self.vehicle.station_on_video:
            self.sched.add_periodic("ground_sync", SYNC_PERIOD_US, self._uplink_tick,
                                    priority=PRIO_LOG, computer="simulator", record=False)

    # -- sockets ---------------------------------------------------------------------------
    def accept_ground_station(self, timeout_s: float = 30.0,
                              stop: StopRequest | None = None) -> bool:
        """Wait for the station's video connection; False if a stop came first."""
        deadline = time.monotonic() + timeout_s
        self.listener.settimeout(0.2)
        while True:
            if stop is not None and stop.requested:
                return False
            try:
                conn, _ = self.listener.accept()
                break
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no ground station connected to the video port "
                                       f"within {timeout_s:.0f} s") from None
        self.listener.settimeout(None)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(LOCKSTEP_TIMEOUT_S)
        self.video = conn
        return True

    def _downlink(self, t_us: int, frame: bytes) -> None:
        self.port.write(frame)

    def _paired(self) -> bool:
        """Did the datagram just read come from the paired ground radio?"""
        if self.radio_peer is None:
            return True
        sender = getattr(self.rx, "last_sender", None)
        return sender is not None and tuple(sender[:2]) == self.radio_peer

    def _wait_radio(self, timeout_s: float) -> None:
        """Wait up to `timeout_s` for uplink frames; hand each to the radio on arrival."""
        self.port.wait(timeout_s)
        if not self.port.is_datagram:  # a serial radio: one transmitter, the paired one
            for d in self.port.read_frames():
                self.vehicle.radio_receive(self.clock.now_us(), d)
            return
        while (d := self.rx.read_datagram()) is not None:  # type: ignore[attr-defined]
            self.vehicle.radio_receive(self.clock.now_us(), d, self._paired())

    def drain_after_end(self, timeout_s: float = 2.0) -> dict[str, int]:
        """After END: wait until the station has closed the video stream (it sends nothing
        after that), then count the uplink frames still in the radio's socket."""
        assert self.video is not None
        self.video.settimeout(timeout_s)
        try:
            while self.video.recv(1 << 16):
                pass
        except OSError:
            pass
        out = {"paired": 0, "unpaired": 0}
        if not self.port.is_datagram:
            out["paired"] = len(self.port.read_frames())
            return out
        while self.rx.read_datagram() is not None:  # type: ignore[attr-defined]
            out["paired" if self._paired() else "unpaired"] += 1
        return out

    def start_camera_process(self) -> None:
        """Realtime: render in a separate process (firmware_sim.render_worker)."""
        assert self.video is not None
        renderer = getattr(self.vehicle, "frame_renderer", None)  # a camera of its own
        self.camera = RenderProcess(self.video, self.cfg.cameras,
                                    None if renderer else self.vehicle.rig.options,
                                    self.cfg.session.seed, self.clock,
                                    listener=self.listener,  # a restarted station reconnects
                                    renderer=renderer, realtime=self.cfg.realtime)
        self.vehicle.exposure_sink = self.camera

    def _frame(self, exposure_us: int, arrival_us: int, images: tuple[np.ndarray, ...],
               camera_ids: tuple[int, ...]) -> None:
        assert self.video is not None
        self.seq += 1
        self.video.sendall(encode_frame(self.seq, exposure_us, arrival_us, images, camera_ids))
        self.frames_sent += 1
        if self.mode == "lockstep":
            self._lockstep_answer()

    def _uplink_tick(self, t_us: int) -> None:
        """Lockstep: tell the station it is `t_us` and take what its sender starts."""
        assert self.video is not None
        self.seq += 1
        self.video.sendall(encode_tick(self.seq, t_us))
        self._lockstep_answer()

    def _lockstep_answer(self) -> None:
        """Simulated time stands still until the station has answered record `seq`: its
        DONE, then exactly the datagrams it announced, each into the modem model at the
        start time its sender gave."""
        assert self.video is not None
        rec = read_record(self.video)
        if not (isinstance(rec, Done) and rec.seq == self.seq):
            raise LockstepError(f"expected DONE for record {self.seq}, got {rec!r}")
        now = self.clock.now_us()
        if any(t < now for t in rec.starts_us):
            raise LockstepError(f"record {self.seq}: a datagram starts before {now} µs")
        deadline = time.monotonic() + LOCKSTEP_TIMEOUT_S
        n = len(rec.starts_us)
        got = 0
        while got < n:
            d = self.rx.read_datagram()  # type: ignore[attr-defined]
            if d is None:
                left_s = deadline - time.monotonic()
                if left_s <= 0:
                    raise LockstepError(f"record {self.seq}: {got} of {n} datagrams arrived")
                select.select([self.rx], [], [], min(left_s, 0.5))
                continue
            if not self._paired():  # another transmitter: not one of the station's
                self.vehicle.radio_receive(now, d, paired=False)
                continue
            self.vehicle.radio_receive(rec.starts_us[got], d)
            got += 1
        self._uplink_wake.request(rec.next_us)


def _host_port(s: str) -> tuple[str, int]:
    host, _, port = s.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"expected HOST:PORT, not {s!r}")
    return host, int(port)


def run_vehicle(cfg: VehicleConfig, mode: str, out: Path, radio: str, ground: str,
                video_listener: socket.socket | None, truth: str = "",
                signing_key: bytes | None = None, stop: StopRequest | None = None,
                radio_peer: str = "") -> dict:
    """Accept the station, fly the session, write summary.json and timing.json; return the
    summary.

    `stop` (SIGINT/SIGTERM, `protocol.shutdown`): the flight ends at the next event, the
    camera process is stopped, the logs closed, and the summary says ``"ended":
    "interrupted"`` with the time reached. A ground station that goes away while stopping
    (it was told too) is not an error then. `radio_peer`: see `VehicleProcess`."""
    stop = stop or StopRequest()
    vp = VehicleProcess(cfg, mode, out, radio, ground, video_listener, truth, signing_key,
                        radio_peer)
    if signing_key is None:
        print("vehicle: WARNING: MAVLink signing is OFF: uplink commands are not "
              "authenticated (--signing-key FILE on both sides)", file=sys.stderr, flush=True)
    stop.on_stop(vp.sched.stop)
    _connect(vp, stop)
    wall0 = time.perf_counter()
    try:
        if not stop.requested:
            vp.sched.run_until(s_to_us(cfg.session.duration_s))
    except (LockstepError, OSError):
        if not stop.requested:  # the station went away because it was told to stop too
            raise
    finally:
        after_end = _wind_down(vp)
    summary = vehicle_summary(mode, cfg, vp.vehicle, vp.sched, time.perf_counter() - wall0,
                              ended=stop.summary_block(cfg.session.duration_s))
    summary["frames_sent"] = vp.frames_sent
    # Uplink datagrams that reached the radio's socket after the session's end (never in
    # the modem model): what was in flight, not lost — for the fuzz's accounting.
    summary["counters"]["radio_after_end"] = after_end
    if vp.camera is not None:
        summary["camera_process"] = vp.camera.stats
    if isinstance(vp.clock, WallClock):
        # Where session time 0 sits on the host's monotonic clock: lets the supervisor check
        # the offset the ground station measures by TIMESYNC against the true one.
        summary["wall_clock_epoch_monotonic_us"] = vp.clock.epoch_monotonic_us
    write_timing(out, mode, cfg, vp.vehicle, vp.sched, process=vp.policy.process_block(),
                 extra_samples=vp.policy.samples(vp.clock.epoch_monotonic_us)
                 if isinstance(vp.clock, WallClock) else None)
    write_summary(out, summary)
    how = f"interrupted ({stop.reason})" if stop.requested else "done"
    print(f"vehicle: {mode} session {how}, {summary['sim_time_s']:.1f} s of "
          f"{cfg.session.duration_s:g} s simulated; {out / 'summary.json'} written",
          file=sys.stderr, flush=True)
    return summary


def _connect(vp: VehicleProcess, stop: StopRequest) -> None:
    """Before the flight: the station's video connection (and the camera process in
    realtime), then session time 0 on a wall clock."""
    if vp.listener is None:
        # No simulated cameras served (`--video-port 0`): the fixes come from a real rig's
        # ground station; the camera task only keeps its bookkeeping, nothing is rendered.
        vp.vehicle.exposure_sink = lambda *a: None
    elif vp.cfg.video_streams or getattr(vp.vehicle, "frame_renderer", None) is not None:
        if vp.accept_ground_station(stop=stop) and vp.mode == "realtime":
            vp.start_camera_process()
    elif vp.vehicle.station_on_video:
        # No frames, but the station follows the session on the video stream: the TICKs of
        # lockstep (`SYNC_PERIOD_US`) and the END.
        vp.accept_ground_station(stop=stop)
    if isinstance(vp.clock, WallClock):
        # The vehicle process runs MCU1's and MCU2's programs: SCHED_FIFO where the host
        # allows, its start-up objects out of the cyclic collector's sight (no multi-ms pause
        # in front of a deadline), the spin that suits the scheduler it got
        # (protocol/realtime_policy.py; the camera process lowers itself).
        vp.policy.start(vp.sched, vp.clock)
        vp.clock.restart()  # session time 0 = now, not when the tasks were tabled
        # In the log at once: what a post-mortem (or a test that kills the process) needs to
        # put host times on the session clock.
        print(f"vehicle: session clock zero at host monotonic {vp.clock.epoch_monotonic_us} "
              "µs", file=sys.stderr, flush=True)


def _wind_down(vp: VehicleProcess) -> dict[str, int]:
    """After the flight: the camera process stopped, END to the station, the logs and
    sockets closed; the uplink datagrams that came after the end (`drain_after_end`)."""
    if vp.camera is not None:
        camera_stats = vp.camera.close()
        vp.frames_sent = int(camera_stats.get("frames_sent", 0))
    after_end = {"paired": 0, "unpaired": 0}
    if vp.video is not None:
        try:
            vp.video.sendall(encode_end())
            after_end = vp.drain_after_end()
        except OSError:
            pass
        vp.video.close()
    vp.vehicle.close()
    vp.port.close()
    return after_end
