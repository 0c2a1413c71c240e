"""MCU2 as a computer: the lateral program, its radio and telemetry, and its task table.

The program (`firmware_sim.mcu2.program.Mcu2`) sees local times (its `ClockView`). Its task
table: the lateral loop, released by each position fix delivered (a sighting or a position,
over the modem or from the ideal sensor); the 10 Hz telemetry tick of its radio; and its
failsafe timer (the vision failsafe and the modem-link monitor, which change nothing until a
failsafe fires). It takes the fixes off its radio (`VISION_POSITION_ESTIMATE`,
`LANDING_TARGET`) and answers TIMESYNC with its own clock.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import can

from firmware_sim.config import FailsafeParams
from firmware_sim.events import EventSink
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.mcu2.radio import Radio, Uplink
from firmware_sim.mcu2.telemetry import TELEMETRY_PERIOD_US, Telemetry
from firmware_sim.parts import released_on_time
from protocol import mavlink_mapping as mm
from protocol.clock import ClockView, SimClock
from protocol.modem_traffic import MCU2_COMPID
from protocol.records import PositionMeasurement, TargetSighting
from protocol.scheduler import PRIO_CONTROL, Scheduler, Task, TaskSpec

Fix = PositionMeasurement | TargetSighting
#: Host time (µs) a release may take on a wall clock before it counts as an overrun.
LATERAL_BUDGET_US = 2000
TELEMETRY_BUDGET_US = 2000
WATCHDOG_BUDGET_US = 1000


class FixObserver:
    """What MCU2's computer tells an observer (the session probe) about each fix; the
    default observes nothing."""

    def on_fix_received(self, exposure_us: int, send_us: int, now_us: int) -> None: ...

    def on_fix_used(self, t_us: int, received: Fix, used: PositionMeasurement | None) -> None:
        ...

    def on_loop_done(self, exposure_us: int, start_us: int, end_us: int) -> None: ...


class Mcu2Computer:
    """MCU2: the lateral position controller fed by fixes; drives M5..M8; owns the radio."""

    name = "mcu2"

    def __init__(self, program: Mcu2, clock: ClockView, sched: Scheduler, radio: Radio,
                 telemetry: Telemetry, link_monitor: LinkMonitor, failsafe: FailsafeParams,
                 on_radio_event: EventSink, observer: FixObserver | None = None) -> None:
        self.program = program
        self.clock = clock
        self.sched = sched
        self.session_clock: SimClock = sched.clock  # type: ignore[assignment]
        self.radio = radio
        self.telemetry = telemetry
        self.link_monitor = link_monitor
        self.failsafe = failsafe
        self._radio_event = on_radio_event
        self.observer = observer or FixObserver()
        self._lateral_task: Task | None = None
        self._watchdog_task: Task | None = None
        radio.on(("VISION_POSITION_ESTIMATE", "LANDING_TARGET"), self._fix_message)
        radio.on("TIMESYNC", self._timesync)

    def task_table(self) -> list[TaskSpec]:
        wd = self.failsafe.watchdog_period_us
        return [
            TaskSpec("lateral_loop", self._lateral, budget_us=LATERAL_BUDGET_US,
                     priority=PRIO_CONTROL, computer=self.name),
            TaskSpec("telemetry", self.telemetry, TELEMETRY_PERIOD_US,
                     phase_us=TELEMETRY_PERIOD_US // 2, budget_us=TELEMETRY_BUDGET_US,
                     priority=PRIO_CONTROL, view=self.clock, computer=self.name),
            # MCU2's failsafe timer: vision staleness and the modem-link monitor. It changes
            # nothing until a failsafe fires, so a flight without one is unchanged by it.
            TaskSpec("failsafe_watchdog", self._watchdog, wd, phase_us=wd // 2,
                     budget_us=WATCHDOG_BUDGET_US, priority=PRIO_CONTROL, view=self.clock,
                     computer=self.name, record=False),
        ]

    def bind(self, tasks: dict[str, Task]) -> None:
        self._lateral_task = tasks["lateral_loop"]
        self._watchdog_task = tasks["failsafe_watchdog"]

    # -- inputs ----------------------------------------------------------------------------
    def deliver_fix(self, t_us: int, fix: Fix) -> None:
        """A fix reaches MCU2 at session time `t_us`: it releases the lateral loop."""
        assert self._lateral_task is not None
        self.sched.trigger(self._lateral_task, t_us, fix)

    def on_can(self, t_us: int, msg: can.Message) -> None:
        self.program.on_can(self.clock.local_us(t_us), msg)

    def _fix_message(self, msg: Any, up: Uplink) -> None:
        try:
            fix = (mm.msg_to_vision_position(msg) if msg.get_type() == "VISION_POSITION_ESTIMATE"
                   else mm.msg_to_target_sighting(msg))
        except ValueError:  # unreachable after the checks; kept as a guard
            self.radio.internal_errors += 1
            return
        self.observer.on_fix_received(fix.exposure_us, up.send_us, up.now_us)
        self.deliver_fix(up.now_us, fix)

    def _timesync(self, msg: Any, up: Uplink) -> None:
        reply = mm.timesync_reply(mm.msg_to_timesync(msg), self.clock.local_us(up.now_us))
        if reply is not None:
            self.radio.send(up.now_us, MCU2_COMPID, mm.timesync_to_msg(reply))

    # -- tasks -----------------------------------------------------------------------------
    def _lateral(self, t_us: int, fix: Fix) -> None:
        local = self.clock.local_us
        stamped = dataclasses.replace(fix, exposure_us=local(fix.exposure_us))
        used = self.program.lateral_loop(local(t_us), stamped)
        self.observer.on_fix_used(t_us, fix, used)
        self.observer.on_loop_done(fix.exposure_us, t_us, self.session_clock.now_us())

    def _watchdog(self, t_us: int) -> None:
        """MCU2's failsafe timer (session `t_us`; MCU2 sees its local time)."""
        assert self._watchdog_task is not None
        local = self.clock.local_us(t_us)
        if not released_on_time(self._watchdog_task, local):
            return  # a release the stalled host ran late: no judgement of staleness
        self.program.watchdog(local)
        silence = self.link_monitor.check(t_us)
        if silence is not None:
            self._radio_event("modem_lost", "failsafe: no ground station (vision failsafe "
                              "holds or lands)", silence)
