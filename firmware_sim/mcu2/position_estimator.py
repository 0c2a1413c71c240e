"""MCU2's latency-aware position filter (filterpy Kalman filter on position, velocity and an
acceleration bias).

A fix arrives long after its camera exposure (capture, vision processing, modem). The filter
therefore lives at *exposure time*: each fix is folded in at its own exposure stamp (predict
from the previous exposure, then update), and the controller gets the state extrapolated from
that exposure to *now* with the accelerations commanded meanwhile — integrated segment by
segment from their history (`command_history.py`), x–y from MCU2's own law and z from
MCU1's — a Smith predictor on the known stamps.

The aircraft does not do exactly what it is commanded: the true airframe is not the model
(a mass 2 % off turns MCU1's vertical command into 0.1 m/s² less than asked), and the laws'
trims cancel what they learn of that. So the filter carries a third state per axis, the
**acceleration bias** b (actual = commanded + b), a slow random walk: it converges to the
constant part of the mismatch and leaves the commanded accelerations — trims included, whose
slow swings in a transient are the loops' own dynamics — to the prediction. Without it the
prediction either carries a constant bias (with the trims) or misses the trims' dynamics
(without them), and at long latencies either makes the slow trim mode ring.

A fix older than the filter's time (reordered by the link) cannot be used and is counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.control.small_matrix import inv3
from firmware_sim.estimation.kalman import KalmanFilter  # filterpy's, without scipy
from firmware_sim.mcu2.command_history import CommandHistory


@dataclass
class PositionEstimate:
    """Position and velocity (scenario frame) at `t_us`."""

    t_us: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]


def _transition(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, B) of x = (p, v, b) per axis (blocks of 3): p += v dt + ½ (u + b) dt², v += (u + b)
    dt, b constant; B maps a constant commanded acceleration u."""
    F = np.eye(9)
    B = np.zeros((9, 3))
    h = 0.5 * dt * dt
    for k in range(3):
        F[k, 3 + k] = dt
        F[k, 6 + k] = h
        F[3 + k, 6 + k] = dt
        B[k, k] = h
        B[3 + k, k] = dt
    return F, B


class _ModelCache:
    """(F, B, Q) per step length in µs, built once.

    Fixes come at a few distinct intervals (the camera period, the link's delays), so the
    matrices repeat; the arrays are read-only and are the very ones `_transition` builds.
    """

    MAX_ENTRIES = 256

    def __init__(self, accel_noise_m_s2: float, bias_walk: float) -> None:
        self.q = accel_noise_m_s2
        self.qb = bias_walk
        self._entries: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def get(self, dt_us: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = self._entries.get(dt_us)
        if e is None:
            dt = dt_us * 1e-6
            F, B = _transition(dt)
            G = B  # white acceleration noise enters like the control input
            Q = G @ G.T * self.q**2
            for k in range(3):
                Q[6 + k, 6 + k] = self.qb**2 * dt  # the bias's random walk
            for a in (F, B, Q):
                a.flags.writeable = False
            if len(self._entries) >= self.MAX_ENTRIES:
                self._entries.clear()
            e = self._entries[dt_us] = (F, B, Q)
        return e


class LatencyAwarePositionFilter:
    """Kalman filter on (p, v, b) driven by the commanded acceleration (module notes)."""

    def __init__(self, accel_noise_m_s2: float, measurement_noise_m: float,
                 commands: CommandHistory | None = None, bias_walk_m_s2: float = 0.02,
                 initial_bias_std_m_s2: float = 0.3) -> None:

        self.q = accel_noise_m_s2
        self.bias_walk = bias_walk_m_s2
        self.commands = commands
        kf = KalmanFilter(dim_x=9, dim_z=3)
        kf.H = np.hstack([np.eye(3), np.zeros((3, 6))])
        kf.R = np.eye(3) * measurement_noise_m**2
        kf.P = np.diag([1.0] * 6 + [initial_bias_std_m_s2**2] * 3)
        kf.inv = inv3  # filterpy's hook for the 3×3 inversion of S (a third of the cost)
        self.kf = kf
        self.t_us: int | None = None
        self.rejected_old = 0
        self.fixes = 0
        self._model = _ModelCache(accel_noise_m_s2, bias_walk_m_s2)

    def _effect(self, t0_us: int, t1_us: int, accel_cmd: tuple[float, float, float] | None
                ) -> np.ndarray:
        """The commanded accelerations' (Δp, Δv, 0) over [t0, t1]: from the history, or a
        constant `accel_cmd` (the older interface, kept for replays)."""
        if accel_cmd is None and self.commands is not None:
            dp, dv = self.commands.effect(t0_us, t1_us)
            return np.array([*dp, *dv, 0.0, 0.0, 0.0])
        u = np.asarray(accel_cmd if accel_cmd is not None else (0.0,) * 3, dtype=float)
        _, B, _ = self._model.get(max(0, t1_us - t0_us))
        return B @ u

    def update(self, exposure_us: int, position: tuple[float, float, float],
               accel_cmd: tuple[float, float, float] | None = None) -> bool:
        """Fold in a fix taken at `exposure_us`; False if it is older than the filter.

        The prediction since the previous exposure integrates `commands` (the history of
        commanded accelerations) when the filter has one and no `accel_cmd` is given; else
        `accel_cmd` as constant over the interval."""
        kf = self.kf
        if self.t_us is None:
            kf.x = np.array([*position, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            self.t_us = exposure_us
            self.fixes += 1
            return True
        if exposure_us <= self.t_us:
            self.rejected_old += 1
            return False
        if self._model.q != self.q or self._model.qb != self.bias_walk:
            self._model = _ModelCache(self.q, self.bias_walk)  # the noise was changed
        # The filter's own F, Q (set rather than passed: filterpy then skips its scalar
        # checks); the commands' effect is added to the predicted state.
        kf.F, _, kf.Q = self._model.get(exposure_us - self.t_us)
        kf.predict()
        kf.x = kf.x + self._effect(self.t_us, exposure_us, accel_cmd)
        kf.update(np.array(position, dtype=float), H=kf.H)
        self.t_us = exposure_us
        self.fixes += 1
        return True

    @property
    def acceleration_bias(self) -> tuple[float, float, float]:
        x = self.kf.x
        return float(x[6]), float(x[7]), float(x[8])

    def estimate_at(self, t_us: int, accel_cmd: tuple[float, float, float] | None = None
                    ) -> PositionEstimate:
        """The state extrapolated from the last exposure to `t_us` (with the command
        history, or a constant `accel_cmd`, as in `update`; the bias with them)."""
        assert self.t_us is not None, "no fix yet"
        t1 = max(self.t_us, t_us)
        F, _, _ = self._model.get(t1 - self.t_us)
        x = F @ self.kf.x + self._effect(self.t_us, t1, accel_cmd)
        return PositionEstimate(t_us, (float(x[0]), float(x[1]), float(x[2])),
                                (float(x[3]), float(x[4]), float(x[5])))
