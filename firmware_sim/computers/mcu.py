"""MCU1's and MCU2's processes: each program on its own clock view, on real wires.

- MCU1: the IMU line is a serial port (the plant's pty slave path, or any pyserial URL / a
  real device); CAN through python-can (`protocol.transports.can_node`); its pulse widths to
  the plant as `PwmOutput` records; its status to MCU2's radio (`mcu1_status`).
- MCU2: CAN; its pulse widths; the GCS's calls on MCU1 (arm, land, parameters) as records to
  MCU1's process (`mcu1_commands`); the modem on UDP to the ground station, as the two-process
  vehicle's radio (`firmware_sim.process`): in lockstep its radio reads exactly the uplink
  datagrams the station's DONE announced (passed on by the plant), each into the modem model
  at the start its sender gave.

The CAN bus is one medium: both links share a `Channel` (its busy time). Each MCU keeps the
whole bus model — its own link and a replica of the other's — and advances the replica with
the other node's announced transmissions before its own events; the lockstep keys give both
the same order as in-process, and the replica's delivery times are checked against the
sender's.
"""

from __future__ import annotations

import select
import socket
import time
from pathlib import Path
from typing import Any

import can

from firmware_sim.computers.mcu1_commands import (
    Mcu1Commands,
    apply_command,
    decode_command,
    encode_command,
)
from firmware_sim.computers.mcu1_status import Mcu1Mirror, Mcu1Snapshot
from firmware_sim.computers.node import (
    WIRE_TIMEOUT_S,
    AnnouncingLink,
    ComputerNode,
    LockstepWireError,
    WireScheduler,
    read_exactly,
    wire_figures,
)
from firmware_sim.computers.truth_scoring import ATTITUDE_ESTIMATES, write_rows
from firmware_sim.process import from_paired_radio
from firmware_sim.vehicle_config import VehicleConfig
from protocol.frame_port import FramePort
from protocol.pwm_record import PwmOutput
from protocol.scheduler import PRIO_DELIVERY
from protocol.transports.can_node import open_can, send_frame
from protocol.transports.record_socket import RecordSocket
from protocol.wire import CanWire


class McuNode(ComputerNode):
    """What both MCUs do: CAN (own link, replica of the other's), PWM records."""

    node = 0
    tx_wire = "can12"
    rx_wire = "can21"
    pwm_wire = "pwm1"

    def __init__(self, cfg: VehicleConfig, out: Path, control: str, can_conn: str,
                 pwm: str, mode: str = "lockstep", **octo_kw: Any) -> None:
        super().__init__(cfg, out, control, mode, **octo_kw)
        self.can_tx, self.can_rx = open_can(can_conn, self.node)
        mine, other = self.can_wires()
        self.link = mine.link
        if not self.realtime:  # lockstep: the other node's replica follows each send
            mine.link = AnnouncingLink(mine.link, self.outbox_list(self.tx_wire),  # type: ignore
                                       lambda: self.runner.current)
        mine.scheduler = WireScheduler(self.sched, self._can_out,  # type: ignore[assignment]
                                       self.realtime)
        self.replica = other
        self.pwm_out = RecordSocket(pwm, listen=False)
        self.program().set_pwm = self._set_pwm
        self.can_latency_us: list[int] = []  # as received: delivery − send, per frame

    def can_wires(self) -> tuple[CanWire, CanWire]:
        raise NotImplementedError

    def program(self) -> Any:
        """This MCU's program (`Octorotor.mcu1` / `.mcu2`)."""
        return getattr(self.octo, self.role)

    def computer(self) -> Any:
        """Its computer: the program's tasks and inputs (`Octorotor.mcu1_computer` / …)."""
        return getattr(self.octo, f"{self.role}_computer")

    def own_parts(self) -> list[object]:
        return [self.computer()]

    def on_can(self, t_us: int, msg: can.Message) -> None:
        self.computer().on_can(t_us, msg)

    def outbox_list(self, wire: str) -> list:
        """The announcements of `wire` (the same list across grants: taken and replaced)."""
        return _Outbox(self, wire)  # type: ignore[return-value]

    def _can_out(self, t_us: int, frame: can.Message) -> None:
        send_frame(self.can_tx, frame)

    def _set_pwm(self, motor: int, pulse_us: int) -> None:
        t, prio, _ = self.runner.current
        self.octo.plant.set_pwm(motor, pulse_us)  # the local view (MCU2's telemetry reads it)
        if self.realtime:
            t, prio = self.clock.now_us(), PRIO_DELIVERY
        self.pwm_out.send(PwmOutput(t, prio, motor, pulse_us).encode())
        if not self.realtime:
            self.announce(self.pwm_wire, [t, prio], (t, prio, 2))

    def arrivals(self, inbox: dict[str, list]) -> list[tuple[list, Any, Any]]:
        """(sender's event key, taker, item) of every announced delivery: `absorb` takes
        them in the senders' key order — the order in-process booked them in, which orders
        deliveries due at one µs (each wire's own items stay in their order)."""
        return [(item[3], self._take_can, item) for item in inbox.get(self.rx_wire, ())]

    def absorb(self, inbox: dict[str, list]) -> None:
        for _, take, item in sorted(self.arrivals(inbox), key=lambda a: a[0]):
            take(item)

    def _take_can(self, item: list) -> None:
        t_send, nbytes, times, _ = item
        mine = self.replica.link.send(t_send, nbytes)
        if mine != times:
            raise LockstepWireError(f"CAN replica: a frame sent at {t_send} µs is "
                                    f"delivered at {mine} here, {times} at its sender")
        for t in times:
            msg = self.can_rx.recv(timeout=WIRE_TIMEOUT_S)
            if msg is None:
                raise LockstepWireError(f"CAN: an announced frame (sent {t_send} µs) "
                                        "did not arrive")
            self.can_latency_us.append(t - t_send)
            self.sched.at(t, self._can_in, msg, priority=PRIO_DELIVERY)

    def _can_in(self, msg: can.Message) -> None:
        self.on_can(self.clock.now_us(), msg)

    def _can_now(self) -> None:
        """Realtime: the frames that came, taken now."""
        while (msg := self.can_rx.recv(timeout=0)) is not None:
            self.can_latency_us.append(0)  # (not measured on the wall clock)
            self.on_can(self.clock.now_us(), msg)

    def inputs(self) -> list[tuple[Any, Any]]:
        return [(self.can_rx, self._can_now)]

    def wind_down(self) -> None:
        super().wind_down()
        self.pwm_out.close()
        for bus in {id(self.can_tx): self.can_tx, id(self.can_rx): self.can_rx}.values():
            bus.shutdown()

    def report(self) -> dict[str, Any]:
        mine, _ = self.can_wires()
        return {"wires": {self.tx_wire: wire_figures(self.link)},
                "received": {self.rx_wire: {"frames": len(self.can_latency_us),
                                            "latency_us": self.can_latency_us}}}


class _Outbox:
    """A list-like that appends to the node's current announcements of one wire."""

    def __init__(self, node: ComputerNode, wire: str) -> None:
        self.node = node
        self.wire = wire

    def append(self, item: Any) -> None:
        t = item[2][0] if item[2] else None
        self.node.announce(self.wire, item, (t, -1, -1) if t is not None else None)


class Mcu1Node(McuNode):
    role = "mcu1"

    def __init__(self, cfg: VehicleConfig, out: Path, control: str, can_conn: str, pwm: str,
                 imu: str, status: str, mode: str = "lockstep", cmd: str = "") -> None:
        super().__init__(cfg, out, control, can_conn, pwm, mode)
        import serial

        self.cmd_in = RecordSocket(cmd, listen=True) if cmd else None

        self.imu_port = serial.serial_for_url(imu, timeout=0 if self.realtime else 0.5)
        self.status_out = RecordSocket(status, listen=False)
        self.imu_latency_us: list[int] = []
        self._events_sent = 0
        self.octo.probe.estimate_log = []  # scored against the plant's truth at the end
        if self.realtime:  # MCU1's status to MCU2's radio after every loop
            loop = self.tasks["attitude_loop"]
            inner = loop.fn

            def loop_then_status(t_us: int) -> None:
                inner(t_us)
                self.after_grant(True)

            loop.fn = loop_then_status

    def can_wires(self) -> tuple[CanWire, CanWire]:
        return self.octo.can_1to2, self.octo.can_2to1


    def arrivals(self, inbox: dict[str, list]) -> list[tuple[list, Any, Any]]:
        return [*((item[3], self._take_imu, item) for item in inbox.get("imu", ())),
                *((item, self._take_cmd, item) for item in inbox.get("cmd", ())),
                *super().arrivals(inbox)]

    def _take_imu(self, item: list) -> None:
        t_send, t, n, _ = item
        data = read_exactly(self.imu_port.read, n, "IMU line")
        self.imu_latency_us.append(t - t_send)
        self.sched.at(t, self._imu_in, data, priority=PRIO_DELIVERY)

    def _take_cmd(self, item: list) -> None:
        """The GCS's call on MCU1, at MCU2's event key."""
        assert self.cmd_in is not None
        t, prio, op, args = decode_command(self.cmd_in.recv(WIRE_TIMEOUT_S))
        self.sched.at(t, apply_command, self.octo, op, args, priority=prio)

    def _imu_in(self, data: bytes) -> None:
        self.octo.mcu1_computer.on_imu_bytes(self.clock.now_us(), data)

    def _imu_now(self) -> None:
        data = self.imu_port.read(4096)
        if data:
            self.imu_latency_us.append(0)
            self.octo.mcu1_computer.on_imu_bytes(self.clock.now_us(), data)

    def inputs(self) -> list[tuple[Any, Any]]:
        extra = [(self.cmd_in, self._cmd_now)] if self.cmd_in is not None else []
        return [(self.imu_port, self._imu_now), *extra, *super().inputs()]

    def _cmd_now(self) -> None:
        assert self.cmd_in is not None
        while True:
            try:
                data = self.cmd_in.sock.recv(1 << 16, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return
            _, _, op, args = decode_command(data)
            apply_command(self.octo, op, args)

    def after_grant(self, ran: bool) -> None:
        """MCU1's status to MCU2's radio, whenever MCU1 ran."""
        if not ran:
            return
        ev = self.octo.events.events
        snap = Mcu1Snapshot.of(self.octo.mcu1, self.octo.plant.pwm, ev[self._events_sent:])
        self._events_sent = len(ev)
        self.status_out.send(snap.encode())
        if not self.realtime:
            self.announce("status", 1, None)

    def wind_down(self) -> None:
        super().wind_down()
        self.imu_port.close()
        self.status_out.close()
        if self.cmd_in is not None:
            self.cmd_in.close()

    def report(self) -> dict[str, Any]:
        rep = super().report()
        rep["received"]["imu"] = {"frames": len(self.imu_latency_us),
                                  "latency_us": self.imu_latency_us}
        write_rows(self.out / ATTITUDE_ESTIMATES, self.octo.probe.estimate_log or [])
        return rep


class Mcu2Node(McuNode):
    role = "mcu2"
    node = 1
    tx_wire = "can21"
    rx_wire = "can12"
    pwm_wire = "pwm2"

    def __init__(self, cfg: VehicleConfig, out: Path, control: str, can_conn: str, pwm: str,
                 status: str, radio: str, ground: str, radio_peer: str = "",
                 signing_key: bytes | None = None, mode: str = "lockstep",
                 cmd: str = "") -> None:
        super().__init__(cfg, out, control, can_conn, pwm, mode,
                         downlink_sink=self._downlink, signing_key=signing_key)
        self.status_in = RecordSocket(status, listen=True)
        self.mirror = Mcu1Mirror(self.octo.mcu1)
        self.octo.telemetry.attitude = self.mirror.attitude_estimate
        self.octo.health.mcu1 = self.mirror.status
        # The GCS's calls on MCU1 (arm, land, its parameters) travel to MCU1's process.
        self.cmd_out = RecordSocket(cmd, listen=False) if cmd else None
        services = self.octo.services
        services.mcu1 = Mcu1Commands(self._command, self.mirror)
        services.params1.subscribe(lambda name, value: self._command("param", name, value))
        self.port = FramePort.open(radio, ground)
        if not self.port.is_datagram and not self.realtime:
            raise ValueError("--radio: lockstep needs a datagram (UDP) modem: it counts the "
                             "station's datagrams per frame")
        self.rx = self.port.rx
        peer = radio_peer.rpartition(":")
        self.radio_peer = (peer[0], int(peer[2])) if radio_peer else None

    def can_wires(self) -> tuple[CanWire, CanWire]:
        return self.octo.can_2to1, self.octo.can_1to2


    def _downlink(self, t_us: int, frame: bytes) -> None:
        self.port.write(frame)

    def _command(self, op: str, *args: Any) -> None:
        if self.cmd_out is None:
            raise LockstepWireError("a GCS command for MCU1, but no --cmd wire to MCU1")
        t, prio, _ = self.runner.current
        if self.realtime:
            t, prio = self.clock.now_us(), PRIO_DELIVERY
        self.cmd_out.send(encode_command(t, prio, op, *args))
        if not self.realtime:
            self.announce("cmd", [t, prio, 1], (t, prio, 0))

    def _paired(self) -> bool:
        return from_paired_radio(self.rx, self.radio_peer)

    def _status(self, data: bytes) -> None:
        snap = Mcu1Snapshot.decode(data)
        self.mirror.update(snap)
        pwm = self.octo.plant.pwm
        pwm[:4] = list(snap.pwm_us)
        for ev in snap.events:  # MCU1's failsafe events: STATUSTEXT down this modem
            self.octo.events.events.append(ev)
            self.octo._event_downlink(ev)  # noqa: SLF001

    def _status_now(self) -> None:
        while True:
            try:
                data = self.status_in.sock.recv(1 << 16, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return
            self._status(data)

    def _radio_now(self) -> None:
        """Realtime: uplink datagrams into the modem model as they come (as the
        vehicle process's radio, `firmware_sim.process`)."""
        if not self.port.is_datagram:  # a serial radio: one transmitter, the paired one
            for d in self.port.read_frames():
                self.octo.radio_receive(self.clock.now_us(), d)
            return
        while (d := self.rx.read_datagram()) is not None:  # type: ignore[attr-defined]
            self.octo.radio_receive(self.clock.now_us(), d, self._paired())

    def inputs(self) -> list[tuple[Any, Any]]:
        return [(self.status_in, self._status_now), (self.rx, self._radio_now),
                *super().inputs()]

    def absorb(self, inbox: dict[str, list]) -> None:
        for _ in inbox.get("status", ()):  # MCU1's state, before any of MCU2's events
            self._status(self.status_in.recv(WIRE_TIMEOUT_S))
        super().absorb(inbox)

    def arrivals(self, inbox: dict[str, list]) -> list[tuple[list, Any, Any]]:
        return [*((item[1], self._take_uplink, item) for item in inbox.get("uplink", ())),
                *super().arrivals(inbox)]

    def _take_uplink(self, item: list) -> None:
        """One datagram the station's DONE announced, into the modem model at its start."""
        deadline = time.monotonic() + WIRE_TIMEOUT_S
        while True:
            d = self.rx.read_datagram()  # type: ignore[attr-defined]
            if d is None:
                if time.monotonic() > deadline:
                    raise LockstepWireError(f"uplink: an announced datagram (start "
                                            f"{item[0]} µs) did not arrive")
                select.select([self.rx], [], [], 0.5)
                continue
            if not self._paired():
                self.octo.radio_receive(self.clock.now_us(), d, paired=False)
                continue
            self.octo.radio_receive(item[0], d)
            return

    def wind_down(self) -> None:
        super().wind_down()
        self.status_in.close()
        self.port.close()
        if self.cmd_out is not None:
            self.cmd_out.close()
