"""Failsafe events: what the vehicle detected, when, and what it did about it — and the
commands it obeyed.

Each MCU reports a state change of one of its failsafes (vision stale, IMU stale, modem
lost, …) through an `EventSink` callable; the vehicle stamps it with *session* time and keeps
it here, so `summary.json` `events[]` can list them and tests can measure reaction times
(event time − the cause's onset). `detection_latency_s` is how long the input had been
missing or bad when the failsafe fired (e.g. the age of the last fix), where that is defined.
Every accepted command that changes the vehicle's state (arm, disarm, land, a setpoint, a
parameter) is an event too, of cause "command" (`EventLog.command`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

# An MCU reports (cause, action, detection latency in s or None); the vehicle adds the time.
EventSink = Callable[[str, str, "float | None"], None]


@dataclass(frozen=True, slots=True)
class FailsafeEvent:
    """One failsafe transition, in session µs."""

    t_us: int
    source: str  # "mcu1" | "mcu2" | "radio"
    cause: str  # e.g. "vision_stale", "vision_recovered", "imu_stale", "modem_lost"
    action: str  # e.g. "hold", "descend", "servo", "disarm"
    detection_latency_s: float | None = None
    detail: dict | None = None  # a command's: what changed, and who sent it

    def to_json(self) -> dict:
        """The summary.json form: {time_s, source, cause, action[, detection_latency_s]
        [, detail]}."""
        d: dict = {"time_s": self.t_us / 1e6, "source": self.source, "cause": self.cause,
                   "action": self.action}
        if self.detection_latency_s is not None:
            d["detection_latency_s"] = self.detection_latency_s
        if self.detail is not None:
            d["detail"] = self.detail
        return d


class EventLog:
    """The vehicle's failsafe events in the order they happened."""

    def __init__(self, now_us: Callable[[], int],
                 listener: Callable[[FailsafeEvent], None] | None = None) -> None:
        self.now_us = now_us
        self.listener = listener
        self.events: list[FailsafeEvent] = []

    def sink(self, source: str) -> EventSink:
        """An `EventSink` for one computer: stamps each report with the session time."""
        def report(cause: str, action: str, latency_s: float | None = None) -> None:
            ev = FailsafeEvent(self.now_us(), source, cause, action, latency_s)
            self.events.append(ev)
            if self.listener is not None:
                self.listener(ev)
        return report

    def command(self, source: str, action: str, detail: dict) -> None:
        """An accepted command that changed the vehicle's state (cause "command"; action
        "arm", "disarm", "land", "setpoint" or "param_set"; `detail` what changed and the
        sender). Not a failsafe: the listener is not told (the GCS has its COMMAND_ACK or
        PARAM_VALUE)."""
        self.events.append(FailsafeEvent(self.now_us(), source, "command", action, None,
                                         detail))

    def to_json(self) -> list[dict]:
        """All events, as summary.json `events[]`."""
        return [e.to_json() for e in self.events]
