"""IDEAL POSITION SENSOR — a stand-in for the stereo vision path, never the default once vision
exists: the true position plus Gaussian noise, sampled every camera period (55 ms), stamped
with its exposure time. Its delivery delay is modelled by the link it is sent on.
"""

from __future__ import annotations

import numpy as np

from protocol.records import PositionMeasurement


class IdealPositionSensor:
    """Truth + N(0, σ²) per axis, from the session's seeded RNG."""

    name = "ideal"

    def __init__(self, noise_m: float, rng: np.random.Generator) -> None:
        self.noise_m = noise_m
        self.rng = rng

    def measure(self, t_us: int, position: list[float]) -> PositionMeasurement:
        n = self.rng.normal(0.0, self.noise_m, 3) if self.noise_m > 0 else np.zeros(3)
        return PositionMeasurement(
            t_us, (position[0] + float(n[0]), position[1] + float(n[1]),
                   position[2] + float(n[2])), None, "ideal")
