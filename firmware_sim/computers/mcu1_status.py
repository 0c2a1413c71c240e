"""MCU1's status as MCU2's radio sees it: a snapshot record after each of MCU1's grants.

In-process MCU2's telemetry and health read MCU1's estimate, status and pulse widths
directly (a documented simplification: in the aircraft they would cross as bytes). Across
processes MCU1 sends this record on a local socket after every grant in which it ran; MCU2
applies it before its next events. The lockstep keys make that exact: MCU2 runs only events
whose key is below MCU1's next one, so between two snapshots MCU1's state does not change.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from firmware_sim.events import FailsafeEvent
from firmware_sim.mcu1.program import Mcu1
from protocol.records import AttitudeEstimate, Mcu1Status


@dataclass(frozen=True)
class Mcu1Snapshot:
    attitude: AttitudeEstimate | None
    armed: bool
    landing: bool
    imu_failed: bool
    initialised: bool
    altitude: Any  # MCU2's altitude record as MCU1 last had it (its t_us judges freshness)
    altitude_stale_s: float
    pwm_us: tuple[int, ...]  # M1..M4 as the plant took them (saturated)
    events: tuple[FailsafeEvent, ...]  # MCU1's events since the previous snapshot

    @classmethod
    def of(cls, mcu1: Mcu1, pwm: list[int], events: list[FailsafeEvent]) -> Mcu1Snapshot:
        return cls(mcu1.attitude_estimate(), mcu1.armed, mcu1.landing, mcu1.imu_fs.failed,
                   mcu1.estimator.initialised, mcu1.altitude, mcu1.altitude_stale_s,
                   tuple(pwm[:4]), tuple(events))

    def encode(self) -> bytes:
        return pickle.dumps(self, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def decode(data: bytes) -> Mcu1Snapshot:
        snap = pickle.loads(data)  # noqa: S301 - our own local socket, our own process tree
        if not isinstance(snap, Mcu1Snapshot):
            raise ValueError("not an MCU1 status snapshot")
        return snap


class Mcu1Mirror:
    """What MCU2's process knows of MCU1: the last snapshot, read as MCU1's own methods
    read their fields (`Mcu1.status` itself, on the snapshot's values)."""

    def __init__(self, mcu1: Mcu1) -> None:
        self.snap = Mcu1Snapshot.of(mcu1, [0, 0, 0, 0], [])
        self._apply()

    def update(self, snap: Mcu1Snapshot) -> None:
        self.snap = snap
        self._apply()

    def _apply(self) -> None:
        s = self.snap
        self._view = SimpleNamespace(
            altitude=s.altitude, altitude_stale_s=s.altitude_stale_s, armed=s.armed,
            landing=s.landing, imu_fs=SimpleNamespace(failed=s.imu_failed),
            estimator=SimpleNamespace(initialised=s.initialised))

    def attitude_estimate(self) -> AttitudeEstimate | None:
        return self.snap.attitude

    def status(self, now_us: int) -> Mcu1Status:
        return Mcu1.status(self._view, now_us)  # type: ignore[arg-type]
