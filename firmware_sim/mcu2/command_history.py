"""The accelerations MCU2 knows were commanded, as a step function of MCU2's local time.

MCU2's latency-aware position filter lives at the fixes' exposure times, 60–70 ms (and with a
slow modem, hundreds of ms) behind now. To bring a fix forward it must integrate what the
aircraft was *commanded* to do over that window — MCU2's own x–y accelerations, set at each
lateral-loop release, and MCU1's vertical one (CAN 0x122, every 20 ms) — not assume that the
latest command held over the whole window (a Smith predictor's internal model). Each command
takes effect `lag_us` after it was given (the rotors' first-order lag, as a dead time).
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections import deque
from itertools import islice

Vec3 = tuple[float, float, float]


class CommandHistory:
    """Piecewise-constant commanded acceleration (scenario frame, m/s²)."""

    def __init__(self, lag_us: int = 0, keep_us: int = 3_000_000) -> None:
        self.lag_us = lag_us
        self.keep_us = keep_us
        self._t: deque[int] = deque()  # times the value changes (lag included)
        self._a: deque[Vec3] = deque()
        self.current: Vec3 = (0.0, 0.0, 0.0)

    def set(self, t_us: int, accel: Vec3) -> None:
        """From `t_us` on (plus the lag) the command is `accel`."""
        if accel == self.current:
            return
        t = t_us + self.lag_us
        if self._t and t <= self._t[-1]:
            self._t.pop()  # two commands at the same instant: the later one holds
            self._a.pop()
        self._t.append(t)
        self._a.append(accel)
        self.current = accel
        while len(self._t) > 1 and self._t[1] < t - self.keep_us:
            self._t.popleft()
            self._a.popleft()

    def value_at(self, t_us: int) -> Vec3:
        """The command in effect at `t_us`."""
        i = bisect_right(self._t, t_us)  # the change times increase (`set`)
        return self._a[i - 1] if i else (0.0, 0.0, 0.0)

    def effect(self, t0_us: int, t1_us: int) -> tuple[Vec3, Vec3]:
        """(Δp, Δv) the commands alone cause over [t0, t1], starting from rest:
        Δv = Σ a_i δ_i, Δp = Σ a_i δ_i (T − τ_i − δ_i/2), segment i lasting δ_i from τ_i."""
        T = (t1_us - t0_us) * 1e-6
        dpx = dpy = dpz = dvx = dvy = dvz = 0.0
        a = self.value_at(t0_us)
        start = t0_us
        lo = bisect_right(self._t, t0_us)
        hi = bisect_left(self._t, t1_us, lo)
        changes = list(zip(islice(self._t, lo, hi), islice(self._a, lo, hi), strict=True))
        for t_next, a_next in (*changes, (t1_us, a)):
            d = (t_next - start) * 1e-6
            if d > 0:
                w = d * (T - (start - t0_us) * 1e-6 - 0.5 * d)
                ax, ay, az = a
                dvx += ax * d
                dvy += ay * d
                dvz += az * d
                dpx += ax * w
                dpy += ay * w
                dpz += az * w
            start, a = t_next, a_next
        return (dpx, dpy, dpz), (dvx, dvy, dvz)
