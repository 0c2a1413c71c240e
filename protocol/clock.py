"""Session clocks in integer microseconds, and per-computer views of them.

Time is a first-class value in the emulator: every sample and message carries an integer-µs
stamp from one `Clock`. `SimClock` is advanced only by the scheduler (lockstep, in-process
sessions: the flight cannot depend on how fast the host runs); `WallClock` follows the host's
monotonic clock and waits for deadlines by sleeping until ~1 ms before them, then spinning.
Each emulated computer (MCU1, MCU2, ground PC) sees the session clock through a `ClockView`
with its own constant offset and crystal drift, because they are separate machines.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

US_PER_S = 1_000_000


def s_to_us(seconds: float) -> int:
    """Seconds (float) to integer microseconds, rounded to nearest."""
    return int(round(seconds * US_PER_S))


def us_to_s(us: int) -> float:
    """Integer microseconds to seconds (float)."""
    return us / US_PER_S


class Clock(Protocol):
    """The one time interface of the emulator."""

    def now_us(self) -> int:
        """Current session time in µs."""
        ...

    def sleep_until(self, t_us: int) -> int:
        """Block (or jump) until session time `t_us`; returns the time actually reached."""
        ...


class SimClock:
    """Simulated time: moves only when the scheduler says so, never backwards."""

    is_simulated = True

    def __init__(self, start_us: int = 0) -> None:
        self._now = int(start_us)

    def now_us(self) -> int:
        return self._now

    def sleep_until(self, t_us: int) -> int:
        if t_us > self._now:
            self._now = int(t_us)
        return self._now


class WallClock:
    """Real time from the host's monotonic clock, zeroed at construction.

    `sleep_until` sleeps until `spin_us` before the deadline, then spins: a plain
    `time.sleep` loop shows ~300 µs p99 lateness on a loaded host, a spin ~1 µs.
    """

    is_simulated = False

    def __init__(self, spin_us: int = 1000, autostart: bool = True) -> None:
        """`autostart=False`: the clock reads 0 until `restart()` — so a task table built
        before a session starts gets its first deadlines at phase + 0·period, not late."""
        self._t0_ns = time.monotonic_ns()
        self._started = autostart
        self.spin_us = int(spin_us)

    def now_us(self) -> int:
        if not self._started:
            return 0
        return (time.monotonic_ns() - self._t0_ns) // 1000

    def restart(self) -> None:
        """Move session time 0 to now (before a session starts: e.g. after waiting for a
        peer to connect, so the first deadlines are not already in the past)."""
        self._t0_ns = time.monotonic_ns()
        self._started = True

    @property
    def epoch_monotonic_us(self) -> int:
        """Session time 0 on the host's monotonic clock (µs), shared by local processes."""
        return self._t0_ns // 1000

    def sleep_until(self, t_us: int) -> int:
        now = self.now_us()
        coarse = t_us - now - self.spin_us
        if coarse > 0:
            time.sleep(coarse / US_PER_S)
        now = self.now_us()
        while now < t_us:
            now = self.now_us()
        return now


@dataclass(frozen=True)
class ClockView:
    """A computer's own reading of session time: local = offset + session·(1 + drift).

    `drift_ppm` models the crystal's frequency error (a +100 ppm MCU counts 100 µs too many
    per second of session time); `offset_us` its constant boot offset. Firmware tasks are
    scheduled in local time, so a drifting MCU really runs its loops at the wrong rate.
    """

    offset_us: int = 0
    drift_ppm: float = 0.0

    def local_us(self, session_us: int) -> int:
        """Session time → this computer's local time (µs, floored)."""
        if self.drift_ppm == 0.0:
            return session_us + self.offset_us
        return self.offset_us + session_us + int((session_us * self.drift_ppm) // 1_000_000)

    def session_us(self, local_us: int) -> int:
        """This computer's local time → the earliest session time at which it is reached."""
        if self.drift_ppm == 0.0:
            return local_us - self.offset_us
        t = (local_us - self.offset_us) / (1.0 + self.drift_ppm * 1e-6)
        s = int(t)
        # Exact inverse of the floor mapping above: the first session µs whose local time
        # has reached `local_us`.
        while self.local_us(s) < local_us:
            s += 1
        while s > 0 and self.local_us(s - 1) >= local_us:
            s -= 1
        return s
