"""Seed 001's vehicle in a session (`[vehicle] kind = "ozawa"`; configs/ozawa/caseN.toml).

The flight is `firmware_sim.ozawa.OzawaQuadrotor` — the same parts, built from the same case,
that `tools.ibvs_harness` flies — with the session's length and seed (`[session]`), plus what
a session vehicle carries: MCU2's radio (`Radio`: the modem model, tlog, signing, ingress
ledgers, the downlink queue), the quadrotor's telemetry tick (`firmware_sim.ozawa_telemetry`),
the law's gains as MAVLink parameters, and the session's files (`ozawa_session_probe`). The
radio's tasks never touch the flight, so the in-process session's trajectory is the harness's.

When the flight leaves the law's or the plant's domain the vehicle does not stop the session:
the reason is kept (summary.json `flight.ended`), an event and a STATUSTEXT say it, and the
flight's tasks stop acting (the aircraft frozen where it ended, its clock kept with the
session's) while the session runs to its duration with the radio up.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.events import EventLog
from firmware_sim.gcs_services import PARAM_TYPES
from firmware_sim.mavlink_params import ParamServer
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.mcu2.radio import Radio
from firmware_sim.ozawa import OzawaQuadrotor
from firmware_sim.ozawa_config import session_case
from firmware_sim.ozawa_session_probe import OzawaSessionProbe
from firmware_sim.ozawa_telemetry import OzawaTelemetry, gain_params
from firmware_sim.parts import bind, task_table
from firmware_sim.radio_vehicle import RadioVehicle
from firmware_sim.vehicle_config import VehicleConfig
from protocol import mavlink_mapping as mm
from protocol.link import Link, LinkConfig
from protocol.modem_traffic import MCU1_COMPID, VEHICLE_SYSID
from protocol.scheduler import Scheduler, Task, TaskSpec
from protocol.telemetry_records import StatusText


def _while_flying(flight: OzawaQuadrotor, fn: Callable[..., Any],
                  idle: Callable[[int], None] | None = None) -> Callable[..., Any]:
    """`fn` while the flight lasts; after, `idle(now)` (or nothing)."""
    def run(t_us: int, *args: Any) -> None:
        if not flight.ended:
            fn(t_us, *args)
        elif idle is not None:
            idle(t_us)
    return run


class OzawaVehicle(RadioVehicle):
    """Seed 001's quadrotor, its radio, telemetry, parameters and files (module docstring)."""

    kind = "ozawa"
    truth_port = False  # the simulator-truth port is the octorotor's (its paper frame)
    position_source = "down_camera"
    rig = None  # no camera rig streams frames to the ground
    station_on_video = True  # lockstep TICKs and the END, as the quadrotor's

    def __init__(self, cfg: VehicleConfig, sched: Scheduler, out_dir: Path | None,
                 frame_sink: Callable[..., None] | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None,
                 truth_sink: Callable[[bytes], None] | None = None,
                 signing_key: bytes | None = None) -> None:
        self.cfg = cfg
        self.case = session_case(cfg.ozawa, cfg.session.duration_s, cfg.session.seed)
        self.sched = sched
        self.clock = sched.clock
        self.links: dict[str, Link] = {}
        self.exposure_sink: Callable[..., None] | None = None
        self.events = EventLog(self.clock.now_us, self._event_downlink)
        self.radio = Radio(cfg.modem, cfg.downlink, cfg.plausibility, sched, self._link,
                           LinkMonitor(int(round(cfg.failsafe.link_lost_s * 1e6)), False),
                           self.events.sink("radio"),
                           out_dir / "modem.tlog" if out_dir else None, signing_key,
                           downlink_sink)
        self.flight = OzawaQuadrotor(self.case, sched, on_end=self.end_flight)
        self.plant = self.flight.plant.plant  # the airframe (its time is the session's)
        self.ended_at_s: float | None = None
        self.probe = OzawaSessionProbe(self.flight.probe, out_dir, cfg.session.truth_rate_hz,
                                       len(self.case.vision.landmarks_m), self.radio.flush)
        self.flight.camera.observers.append(self.probe.on_frame)
        self._exposures: list[int] = []
        self.vision_paths: list[tuple[int, int]] = []  # (exposure, first command on it) µs
        self.flight.camera.observers.append(lambda t_us, uv: self._exposures.append(t_us))
        self._wrap_actuate()
        self.telemetry = OzawaTelemetry(self.radio, self.flight, self.flight.computer.clock)
        self.params = gain_params(self.flight)
        self.param_server = ParamServer(self.params, VEHICLE_SYSID, MCU1_COMPID)
        self.radio.on(PARAM_TYPES, self._param)
        self.parts = [self.telemetry, self.probe]

    def _link(self, name: str, config: LinkConfig, channel: Any = None) -> Link:
        link = Link(name, config, seed=self.cfg.session.seed, channel=channel)
        self.links[name] = link
        return link

    def _wrap_actuate(self) -> None:
        """Time the camera → command path: each frame's exposure to the first (τ1, τ2) the
        law forms after it (the on-board computer's `actuate`, observed, unchanged)."""
        computer, actuate = self.flight.computer, self.flight.computer.actuate

        def observed(thrust_n: float, torque_nm: np.ndarray) -> None:
            actuate(thrust_n, torque_nm)
            if self._exposures:
                now = self.clock.now_us()
                self.vision_paths.extend((t, now) for t in self._exposures)
                self._exposures.clear()
        computer.actuate = observed

    # -- the task table --------------------------------------------------------------------
    def task_table(self) -> list[TaskSpec]:
        """The flight's rows (each acting only while the flight lasts), then the radio's
        telemetry and the files."""
        def hold(t_us: int) -> None:  # the frozen aircraft keeps the session's time
            self.plant.t_us = t_us

        flight = [dataclasses.replace(s, fn=_while_flying(
            self.flight, s.fn, hold if s.name == "physics" else None))
            for s in self.flight.task_table()]
        return [*flight, *task_table(self.parts)]

    def bind(self, tasks: dict[str, Task]) -> None:
        self.flight.bind(tasks)
        bind(self.parts, tasks)

    def end_flight(self, reason: str) -> None:
        """The flight left its domain (`OzawaQuadrotor.stop`): say so; the session goes on."""
        self.ended_at_s = self.clock.now_us() * 1e-6
        self.events.sink("ibvs")("flight_ended", "frozen")
        text = f"flight ended: {reason}"[:50]
        self.radio.send(self.clock.now_us(), MCU1_COMPID,
                        mm.status_text_to_msg(StatusText("critical", text)))

    # -- MAVLink (firmware_sim.radio_vehicle) ------------------------------------------------
    param_source = "ibvs"

    def gain_table(self) -> Any:
        """The table of the law's gains the GCS tunes."""
        return self.params

    def summary_blocks(self, sched: Scheduler) -> dict:
        from firmware_sim.ozawa_report import summary_blocks

        return summary_blocks(self, sched)

    def triggered_period_us(self) -> int:
        return self.case.vision.period_us  # ibvs_frame: one release per camera frame

    def timing_blocks(self, tasks: dict) -> dict:
        from firmware_sim.ozawa_report import timing_blocks

        return timing_blocks(self, tasks)

    def timing_arrays(self) -> dict[str, np.ndarray]:
        from firmware_sim.ozawa_report import timing_arrays

        return timing_arrays(self)
