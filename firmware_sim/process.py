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
  the host or the ground station is. Lookahead: a frame's DONE is needed only by its
  arrival + the station's lead (its modelled processing time) or the last wake-up it asked
  for, whichever is first — the vehicle flies on until then while the station's vision runs
  (the DONE's events take scheduler places reserved at the arrival, so they order as if it
  had been taken then); the in-line cameras' frames are written at their exposure when
  nothing else can reach the station first (`send_frames_at_exposure`).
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
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.parts.cameras import Cameras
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
from protocol.video_link import (
    Done,
    encode_end,
    encode_tick,
    read_record,
    send_frame,
    tune_stream,
)

LOCKSTEP_TIMEOUT_S = 60.0
#: Lockstep with a vehicle that sends no frames (seed 002's quadrotor processes its camera on
#: board): a TICK this often hands the station the time, so what a GCS sends rides up the
#: modem within this much session time, as it would ride with the next frame.
SYNC_PERIOD_US = 50_000
#: Lockstep: a DONE due later is taken by an event this early at its instant (before every
#: task and delivery there).
PRIO_LOCKSTEP = -1
#: Scheduler insertion places reserved per deferred DONE (`Scheduler.reserve_order`): its
#: datagrams' deliveries, duplicates and the sender's wake-up, far more than any DONE needs.
ORDER_PLACES = 1 << 20


@dataclass
class _Awaited:
    """A record sent in lockstep whose DONE is not taken yet."""

    seq: int
    t_us: int  # its session time (arrival, TICK time): no start may come before
    due_us: int  # the DONE must be taken by then (before any event later than this)
    mark: int  # the scheduler's insertion places reserved when it was sent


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
        # Lockstep: records sent whose DONE is still to take (oldest first), and the
        # station's lead (its last DONE's lead_us: None until it gave one).
        self._awaited: deque[_Awaited] = deque()
        self.lead_us: int | None = None
        self.dones_deferred = 0
        self.done_wait_s = 0.0  # wall time spent waiting for DONE records
        # Lockstep frames sent at their exposure (send_frames_at_exposure): the one on its
        # way (exposure µs, seq) and the rendered ones held for their arrival.
        self._cams: Cameras | None = None
        self._observe_arrival: Callable[[int, int], None] | None = None
        self._sent_early: tuple[int, int] | None = None
        self._held: dict[int, list] = {}
        self.frames_sent_at_exposure = 0
        self._end_us = s_to_us(cfg.session.duration_s)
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
        tune_stream(conn)  # TCP_NODELAY; a FRAME fits the send buffer whole
        conn.settimeout(LOCKSTEP_TIMEOUT_S)
        self.video = conn
        return True

    def _downlink(self, t_us: int, frame: bytes) -> None:
        self.port.write(frame)

    def _paired(self) -> bool:
        return from_paired_radio(self.rx, self.radio_peer)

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

    def send_frames_at_exposure(self) -> None:
        """Lockstep with the octorotor's in-line cameras: render at the exposure (as in line:
        the same code, pose and random stream) and, when nothing else can reach the station
        before the frame's modelled arrival, send it at once, stamped with that arrival —
        the station's vision then runs while the vehicle flies the USB link's delay and the
        station's lead. Otherwise (and for any other camera) the frame goes at its arrival."""
        cams = getattr(self.vehicle, "cameras", None)
        if not (isinstance(cams, Cameras) and cams.exposure_sink is None
                and getattr(self.vehicle, "frame_renderer", None) is None):
            return
        self._cams = cams
        self._observe_arrival = cams.on_arrival
        cams.exposure_sink = self._exposed
        cams.on_arrival = self._arrived

    def _exposed(self, t_us: int, rotation: np.ndarray, position: tuple[float, ...],
                 blank: bool, arrivals: list[int]) -> None:
        """The cameras' exposure (`Cameras.expose` with an exposure sink): render in line."""
        cams = self._cams
        images = cams.rig.render(np.array(rotation), np.array(position), cams.rng)
        if blank:  # injected: lens covered
            images = tuple(np.zeros_like(im) for im in images)
        if not arrivals:
            return  # lost on the USB link (rendered all the same: the random stream)
        if (len(arrivals) == 1 and arrivals[0] <= self._end_us and not self._held
                and not self._awaited and self._sent_early is None
                and (self._uplink_wake.wanted_us is None
                     or self._uplink_wake.wanted_us > arrivals[0])):
            # Nothing goes to the station before this arrival: no DONE is out, no frame
            # is on its way, no wake-up comes first, and the frame arrives in the session.
            self._send(t_us, arrivals[0], images)
            self._sent_early = (t_us, self.seq)
            self.frames_sent_at_exposure += 1
            return
        self._held[t_us] = [images, len(arrivals)]

    def _arrived(self, exposure_us: int, t_us: int) -> None:
        """A frame's modelled arrival (`Cameras._arrives`): where an in-line camera hands
        the frame to the session — sent now, or (sent at its exposure) its DONE awaited
        from now."""
        if self._observe_arrival is not None:
            self._observe_arrival(exposure_us, t_us)
        if self._sent_early is not None and self._sent_early[0] == exposure_us:
            seq = self._sent_early[1]
            self._sent_early = None
            self._await(seq, t_us, self._frame_due(t_us))
            return
        held = self._held.get(exposure_us)
        if held is None:
            return
        held[1] -= 1
        if not held[1]:
            del self._held[exposure_us]
        self._frame(exposure_us, t_us, held[0], self._cams.rig.camera_ids)

    def _send(self, exposure_us: int, arrival_us: int, images: tuple[np.ndarray, ...],
              camera_ids: tuple[int, ...] | None = None) -> None:
        assert self.video is not None
        self.seq += 1
        send_frame(self.video, self.seq, exposure_us, arrival_us, images,
                   camera_ids if camera_ids is not None else self._cams.rig.camera_ids)
        self.frames_sent += 1

    def _frame(self, exposure_us: int, arrival_us: int, images: tuple[np.ndarray, ...],
               camera_ids: tuple[int, ...]) -> None:
        self._send(exposure_us, arrival_us, images, camera_ids)
        if self.mode == "lockstep":
            self._await(self.seq, arrival_us, self._frame_due(arrival_us))

    def _frame_due(self, now: int) -> int:
        """When the DONE of a FRAME sent now must be in: nothing the station starts for it
        starts before now + its lead, nor before the wake-up it asked for last (what was
        queued before may start then) — so no event of the modem model comes before."""
        if self.lead_us is None:
            return now
        due = now + self.lead_us
        wanted = self._uplink_wake.wanted_us
        if wanted is not None and wanted >= now:
            due = min(due, wanted)
        return due  # (a DONE still out that asks for an earlier wake-up moves it: see
        #             _lockstep_answer)

    def _uplink_tick(self, t_us: int) -> None:
        """Lockstep: tell the station it is `t_us` and take what its sender starts (at
        once: what it starts may start now)."""
        assert self.video is not None
        self._take_awaited(len(self._awaited))  # (none: each was due by now)
        self.seq += 1
        self.video.sendall(encode_tick(self.seq, t_us))
        self._await(self.seq, t_us, t_us)

    def _await(self, seq: int, t_us: int, due_us: int) -> None:
        """Record `seq` (of session time `t_us`: nothing it starts may start earlier) is
        sent and, in the session, handed over now: take its DONE now, or by `due_us` — the
        vehicle flies on meanwhile, its events ordered as if the DONE had been taken now."""
        now = self.clock.now_us()
        if due_us <= now and not self._awaited:
            self._lockstep_answer(seq, t_us)
            return
        self._awaited.append(_Awaited(seq, t_us, due_us,
                                      self.sched.reserve_order(ORDER_PLACES)))
        self.dones_deferred += 1
        self.sched.at(due_us, self._take_awaited_until, seq, priority=PRIO_LOCKSTEP)

    def _take_awaited_until(self, seq: int) -> None:
        """The event at a DONE's due time: take it (and every earlier one still out)."""
        self._take_awaited(sum(1 for a in self._awaited if a.seq <= seq))

    def _take_awaited(self, n: int) -> None:
        for _ in range(n):
            a = self._awaited.popleft()
            with self.sched.inserting_as_of(a.mark, ORDER_PLACES):
                self._lockstep_answer(a.seq, a.t_us)

    def finish_lockstep(self) -> None:
        """After the flight: take the DONEs still out (their datagrams enter the modem model
        as they would have when sent; what they schedule lies beyond the end)."""
        self._take_awaited(len(self._awaited))

    def _lockstep_answer(self, seq: int, t_us: int) -> None:
        """Simulated time has not passed what the station may start for record `seq`: take
        its DONE, then exactly the datagrams it announced, each into the modem model at the
        start time its sender gave (none may start before the record's time `t_us`)."""
        assert self.video is not None
        w0 = time.perf_counter()
        rec = read_record(self.video)
        self.done_wait_s += time.perf_counter() - w0
        if not (isinstance(rec, Done) and rec.seq == seq):
            raise LockstepError(f"expected DONE for record {seq}, got {rec!r}")
        now = self.clock.now_us()
        if any(t < t_us for t in rec.starts_us):
            raise LockstepError(f"record {seq}: a datagram starts before {t_us} µs")
        if any(t < now for t in rec.starts_us) or (rec.next_us is not None
                                                   and rec.next_us < now):
            raise LockstepError(
                f"record {seq}: the station started a datagram (or asked to be woken) before "
                f"{now} µs, earlier than its lead of {self.lead_us} µs allowed")
        self.lead_us = rec.lead_us
        deadline = time.monotonic() + LOCKSTEP_TIMEOUT_S
        n = len(rec.starts_us)
        got = 0
        while got < n:
            d = self.rx.read_datagram()  # type: ignore[attr-defined]
            if d is None:
                left_s = deadline - time.monotonic()
                if left_s <= 0:
                    raise LockstepError(f"record {seq}: {got} of {n} datagrams arrived")
                select.select([self.rx], [], [], min(left_s, 0.5))
                continue
            if not self._paired():  # another transmitter: not one of the station's
                self.vehicle.radio_receive(now, d, paired=False)
                continue
            self.vehicle.radio_receive(rec.starts_us[got], d)
            got += 1
        self._uplink_wake.request(rec.next_us)
        if rec.next_us is not None:  # a DONE still out must be in by then
            for a in self._awaited:
                if a.due_us > rec.next_us:
                    a.due_us = rec.next_us
                    self.sched.at(rec.next_us, self._take_awaited_until, a.seq,
                                  priority=PRIO_LOCKSTEP)


def from_paired_radio(rx: Any, radio_peer: tuple[str, int] | None) -> bool:
    """Did the datagram just read from `rx` come from the paired ground radio (`radio_peer`,
    None: any sender is)?"""
    if radio_peer is None:
        return True
    sender = getattr(rx, "last_sender", None)
    return sender is not None and tuple(sender[:2]) == radio_peer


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
    cpu0 = time.process_time()
    try:
        if not stop.requested:
            vp.sched.run_until(s_to_us(cfg.session.duration_s))
            if not stop.requested:
                vp.finish_lockstep()
    except (LockstepError, OSError):
        if not stop.requested:  # the station went away because it was told to stop too
            raise
    finally:
        cpu_s = time.process_time() - cpu0
        after_end = _wind_down(vp)
    summary = vehicle_summary(mode, cfg, vp.vehicle, vp.sched, time.perf_counter() - wall0,
                              ended=stop.summary_block(cfg.session.duration_s))
    summary["frames_sent"] = vp.frames_sent
    if mode == "lockstep":  # DONEs taken later than their record was sent (the lookahead)
        summary["lockstep"] = {"records": vp.seq, "dones_deferred": vp.dones_deferred,
                               "lead_us": vp.lead_us,
                               "frames_sent_at_exposure": vp.frames_sent_at_exposure,
                               "done_wait_s": round(vp.done_wait_s, 4),
                               "vehicle_cpu_s": round(cpu_s, 4)}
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
        if vp.accept_ground_station(stop=stop):
            if vp.mode == "realtime":
                vp.start_camera_process()
            else:
                vp.send_frames_at_exposure()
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
    vp.policy.stop()  # the idle pollers (realtime)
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
