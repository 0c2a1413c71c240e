"""MCU2 turns the cameras' view of the target into the aircraft's position (section III–IV).

The ground PC sends where it saw the target's gravity centre *relative to the aircraft*, in the
body frame, at the exposure time (LANDING_TARGET); the orientation is the IMU's (MCU1's
estimate, over CAN), as in the paper: stereo for the position, the IMU for the attitude. With
R(t_e) the attitude at the exposure t_e and c the centre's known place in the scenario frame,

    ξ(t_e) = c − R(t_e) · p_B.

The rotation happens here, on board, because MCU2 has MCU1's attitude at 50 Hz with a short
history and can take it *at the exposure* — ~60 ms before the fix arrives — while on the ground
it would need attitude telemetry stamped at the exposure over the narrow modem
(docs/architecture.md, "The position fix").
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from protocol.frames import euler_zyx_to_R, wrap_pi
from protocol.records import PositionMeasurement, TargetSighting


class AttitudeHistory:
    """MCU1's attitude frames as MCU2 received them, for the last `keep_us`.

    Each entry is stamped with its receive time minus `age_us` — the nominal time from the IMU
    sample to the frame's arrival (MCU1's loop phase after the sample plus the CAN frame) — so
    that it stands for the instant the attitude describes.
    """

    def __init__(self, keep_us: int = 1_000_000, age_us: int = 0) -> None:
        self.keep_us = keep_us
        self.age_us = age_us
        self._t: deque[int] = deque()
        self._e: deque[tuple[float, float, float]] = deque()

    def add(self, received_us: int, euler: tuple[float, float, float]) -> None:
        t = received_us - self.age_us
        if self._t and t <= self._t[-1]:
            return  # out of order: keep the history monotonic
        self._t.append(t)
        self._e.append(euler)
        while self._t and self._t[0] < t - self.keep_us:
            self._t.popleft()
            self._e.popleft()

    def at(self, t_us: int, max_extrapolation_us: int = 50_000
           ) -> tuple[float, float, float] | None:
        """(ψ, θ, φ) at `t_us`, linearly between the bracketing entries (ψ unwrapped); the
        newest entry up to `max_extrapolation_us` after it; None outside the history."""
        ts = self._t
        if not ts or t_us < ts[0] or t_us > ts[-1] + max_extrapolation_us:
            return None
        if t_us >= ts[-1]:
            return self._e[-1]
        # Entries are 20 ms apart and the exposure is ~60 ms back: search from the newest.
        k = len(ts) - 1
        while ts[k - 1] > t_us:
            k -= 1
        t0, t1 = ts[k - 1], ts[k]
        (p0, th0, ph0), (p1, th1, ph1) = self._e[k - 1], self._e[k]
        w = (t_us - t0) / (t1 - t0)
        return (wrap_pi(p0 + w * wrap_pi(p1 - p0)), th0 + w * (th1 - th0),
                ph0 + w * (ph1 - ph0))


def position_from_sighting(s: TargetSighting, euler: tuple[float, float, float],
                           target_centre_m: tuple[float, float, float]) -> PositionMeasurement:
    """ξ = c − R(ψ, θ, φ)·p_B at the sighting's exposure (module notes)."""
    R = euler_zyx_to_R(*euler)
    p = np.asarray(target_centre_m, dtype=float) - R @ np.asarray(s.position_body_m, float)
    x, y, z = (float(v) for v in p)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise ValueError("non-finite position from a sighting")
    return PositionMeasurement(s.exposure_us, (x, y, z), euler[0], s.source)
