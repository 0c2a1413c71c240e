"""The plant's process: the true airframe, the IMU, the cameras and the session probe.

Wires: the IMU's 26-byte frames leave on a serial line (a pty it creates — its slave path is
MCU1's serial port — or any pyserial URL); the MCUs' pulse widths arrive as `PwmOutput`
records on two local sockets (one per MCU's harness) and are applied at their key, so from
the plant's next physics step, as in-process; the cameras' frames go to the ground station
over the video TCP stream with the two-process lockstep protocol (`firmware_sim.process`):
the station's DONE announces the uplink datagrams it started, which this process passes on
to MCU2 (they travel to MCU2's radio on UDP, not through here).
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.computers.node import (
    WIRE_TIMEOUT_S,
    ComputerNode,
    LockstepWireError,
    WireScheduler,
    wire_figures,
)
from firmware_sim.computers.truth_scoring import (
    EXPOSURE_TRUTH,
    IMU_TRUTH,
    write_exposure_truth,
    write_rows,
)
from firmware_sim.process import LockstepError
from firmware_sim.vehicle_config import VehicleConfig
from protocol.modem_sender import WakeTimer
from protocol.pwm_record import PwmOutput
from protocol.scheduler import PRIO_DELIVERY
from protocol.transports.pty import create_pty
from protocol.transports.record_socket import RecordSocket
from protocol.video_link import Done, encode_end, encode_frame, encode_tick, read_record


class PlantNode(ComputerNode):
    role = "plant"

    def __init__(self, cfg: VehicleConfig, out: Path, control: str, pwm: list[str],
                 video_listener: socket.socket | None, mode: str = "lockstep") -> None:
        super().__init__(cfg, out, control, mode, frame_sink=self._frame)
        # IMU → MCU1: the frames leave on a pty (MCU1 opens the slave path as its port).
        self.pty = create_pty()
        self.imu_lookahead_us = self.octo.links["imu_serial"].config.serialisation_us(26)
        self.octo.imu.wire.scheduler = WireScheduler(self.sched, self._imu_bytes,
                                                     self.realtime)
        self.pwm_in = [RecordSocket(c, listen=True) for c in pwm]
        self.listener = video_listener
        self.video: socket.socket | None = None
        self.seq = 0
        self.frames_sent = 0
        self._uplink_wake = WakeTimer(self.sched, self._uplink_tick)
        self.camera: Any = None
        # What the supervisor scores MCU2's fixes and MCU1's estimates against.
        self.octo.probe.imu_log = []
        if cfg.session.position_source == "stereo":
            self.octo.probe.exposure_log = []

    def own_parts(self) -> list[object]:
        o = self.octo
        return [p for p in (o.imu, o.pilot, o.ideal, o.cameras, o.probe) if p is not None]

    def hello_info(self) -> dict[str, Any]:
        return {"imu_serial": self.pty.slave_path,
                "imu_lookahead_us": self.imu_lookahead_us}

    def accept_station(self, timeout_s: float = 60.0) -> None:
        assert self.listener is not None
        self.listener.settimeout(timeout_s)
        conn, _ = self.listener.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(WIRE_TIMEOUT_S)
        self.video = conn

    # -- wires out ---------------------------------------------------------------------------
    def _imu_bytes(self, t_us: int, data: bytes) -> None:
        """One IMU frame on the line, to be delivered at `t_us` (the link model's time,
        as `SerialWire.write` books it in-process)."""
        if self.realtime:  # held until its delivery time by the wire's stand-in scheduler
            self.pty.write(data)
            return
        now = self.clock.now_us()
        if t_us - now < self.imu_lookahead_us:  # the horizon MCU1 was granted assumed this
            raise LockstepWireError(f"IMU line: a frame sent at {now} µs delivered at {t_us} "
                                    f"µs, sooner than its serialisation "
                                    f"({self.imu_lookahead_us} µs, the lockstep lookahead)")
        self.pty.write(data)
        self.announce("imu", [now, t_us, len(data), list(self.runner.current)],
                      (t_us, -1, -1))

    def _frame(self, exposure_us: int, arrival_us: int, images: tuple[np.ndarray, ...],
               camera_ids: tuple[int, ...]) -> None:
        assert self.video is not None
        self.seq += 1
        self.video.sendall(encode_frame(self.seq, exposure_us, arrival_us, images, camera_ids))
        self.frames_sent += 1
        self._answer()

    def _uplink_tick(self, t_us: int) -> None:
        assert self.video is not None
        self.seq += 1
        self.video.sendall(encode_tick(self.seq, t_us))
        self._answer()

    def _answer(self) -> None:
        """The station's DONE for record `seq`: its uplink starts go to MCU2 (whose radio
        reads exactly that many datagrams), its `next` is a TICK here."""
        assert self.video is not None
        rec = read_record(self.video)
        if not (isinstance(rec, Done) and rec.seq == self.seq):
            raise LockstepError(f"expected DONE for record {self.seq}, got {rec!r}")
        now = self.clock.now_us()
        if any(t < now for t in rec.starts_us):
            raise LockstepError(f"record {self.seq}: a datagram starts before {now} µs")
        for t in rec.starts_us:
            self.announce("uplink", [int(t), list(self.runner.current)], (int(t), -1, -1))
        self._uplink_wake.request(rec.next_us)

    # -- wires in ----------------------------------------------------------------------------
    def absorb(self, inbox: dict[str, list]) -> None:
        for i, name in enumerate(("pwm1", "pwm2")):
            for _ in inbox.get(name, ()):
                rec = PwmOutput.decode(self.pwm_in[i].recv(WIRE_TIMEOUT_S))
                # At the MCU's key: after the plant's own events of that instant below it,
                # before the next physics step (PRIO_PHYSICS) — as in-process.
                self.sched.at(rec.t_us, self.octo.plant.set_pwm, rec.motor, rec.pulse_us,
                              priority=rec.priority)

    # -- realtime --------------------------------------------------------------------------
    def realtime_start(self) -> None:
        """The cameras render in a process of their own (`firmware_sim.render_worker`), which
        writes each frame on the video stream at its modelled arrival."""
        from firmware_sim.render_worker import RenderProcess

        if self.video is None:
            self.octo.exposure_sink = lambda *a: None
            return
        kw = {"realtime": self.cfg.realtime} if hasattr(self.cfg, "realtime") else {}
        self.camera = RenderProcess(self.video, self.cfg.cameras, self.octo.rig.options,
                                    self.cfg.session.seed, self.clock, listener=self.listener,
                                    **kw)
        self.octo.exposure_sink = self.camera

    def inputs(self) -> list[tuple[Any, Any]]:
        return [(s, lambda s=s: self._pwm_now(s)) for s in self.pwm_in]

    def _pwm_now(self, sock: RecordSocket) -> None:
        """Realtime: the pulse widths that came, applied now (after the plant's catch-up)."""
        while True:
            try:
                data = sock.sock.recv(64, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return
            sock.received += 1
            rec = PwmOutput.decode(data)
            self.sched.at(self.clock.now_us(), self.octo.plant.set_pwm, rec.motor,
                          rec.pulse_us, priority=PRIO_DELIVERY)

    def wind_down(self) -> None:
        self.stop_policy()
        if self.camera is not None:
            stats = self.camera.close()
            self.frames_sent = int(stats.get("frames_sent", 0))
        if self.video is not None:
            try:
                self.video.sendall(encode_end())
                self.video.settimeout(2.0)
                while self.video.recv(1 << 16):
                    pass
            except OSError:
                pass
            self.video.close()
        self.octo.close()
        self.pty.close()
        for s in self.pwm_in:
            s.close()

    def report(self) -> dict[str, Any]:
        probe = self.octo.probe
        if probe.exposure_log is not None:
            write_exposure_truth(self.out / EXPOSURE_TRUTH, probe.exposure_log)
        if probe.imu_log is not None:
            write_rows(self.out / IMU_TRUTH, probe.imu_log)
        return {"frames_sent": self.frames_sent, "truth_rows": probe.truth.rows,
                "hover": probe.truth.hover.figures() if probe.truth.hover else None,
                "wires": {"imu_serial": wire_figures(self.octo.links["imu_serial"]),
                          "video": wire_figures(self.octo.links["video"])}
                if "video" in self.octo.links else
                {"imu_serial": wire_figures(self.octo.links["imu_serial"])},
                "pwm_records": [s.received for s in self.pwm_in]}

