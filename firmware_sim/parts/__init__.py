"""A vehicle's parts, each behind a small interface the paper's implementation is the first
to satisfy.

A vehicle (`firmware_sim.kinds`: chosen by `[vehicle] kind`) is a composition of a plant
(`Plant`: the rigid body its rotors push), sensors (the IMU, a position source, a camera rig),
on-board computers (`Computer`: a program on its own clock) and an observer of the flight
(`firmware_sim.session_probe`). Every part that does work in time declares it as data — a
task table (`Part.task_table() -> list[TaskSpec]`, AP_Scheduler-style) — which the vehicle
enters into the session's scheduler in the order of its parts; a part that needs its entered
tasks back (to judge a release's lateness) gets them in `bind`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from protocol.clock import ClockView
from protocol.scheduler import Task, TaskSpec


@runtime_checkable
class Part(Protocol):
    """Something that works in time: its rows of the vehicle's task table."""

    def task_table(self) -> list[TaskSpec]: ...


@runtime_checkable
class Computer(Part, Protocol):
    """An on-board computer: a program released on its own clock (offset, drift)."""

    name: str
    clock: ClockView


@runtime_checkable
class Plant(Protocol):
    """The simulated airframe: integrated by fixed steps, observed by sensors and probes,
    driven by pulse widths."""

    t_us: int
    pos: Sequence[float]
    vel: Sequence[float]
    rates: Sequence[float]
    specific_force: Sequence[float]
    pwm: Sequence[int]

    def step(self, t_us: int) -> None: ...

    def rotation(self) -> object: ...

    def euler(self) -> tuple[float, float, float]: ...

    def set_pwm(self, motor: int, pulse_us: int) -> None: ...


#: A watchdog release later than this (a stalled host, WallClock) does not judge staleness.
STALL_US = 10_000


def released_on_time(task: Task, local_us: int) -> bool:
    """False for a release the host ran more than `STALL_US` late (WallClock only): a
    catch-up after the emulator's own process stalled, when every input is late too — the
    failsafe watchdogs skip it rather than mistake the host for a failed sensor."""
    return local_us - task.local_deadline(task.k) <= STALL_US


def task_table(parts: Sequence[object]) -> list[TaskSpec]:
    """The vehicle's whole table: each part's rows, in the parts' order."""
    return [spec for p in parts if isinstance(p, Part) for spec in p.task_table()]


def bind(parts: Sequence[object], tasks: dict[str, Task]) -> None:
    """Hand the entered tasks to the parts that ask for them."""
    for p in parts:
        fn = getattr(p, "bind", None)
        if fn is not None:
            fn(tasks)
