"""MCU2's latency-aware position filter (filterpy Kalman filter on position and velocity).

A fix arrives long after its camera exposure (capture, vision processing, modem). The filter
therefore lives at *exposure time*: each fix is folded in at its own exposure stamp (predict
from the previous exposure, then update), and the controller gets the state extrapolated from
that exposure to *now* with the accelerations commanded meanwhile — integrated segment by
segment from their history (`command_history.py`), x–y from MCU2's own law and z from
MCU1's. A fix older than the filter's time (reordered by the link) cannot be used and is
counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from firmware_sim.control.small_matrix import inv3
from firmware_sim.mcu2.command_history import CommandHistory


@dataclass
class PositionEstimate:
    """Position and velocity (scenario frame) at `t_us`."""

    t_us: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]


def _transition(dt: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.eye(6)
    F[0, 3] = F[1, 4] = F[2, 5] = dt
    B = np.zeros((6, 3))
    B[0, 0] = B[1, 1] = B[2, 2] = 0.5 * dt * dt
    B[3, 0] = B[4, 1] = B[5, 2] = dt
    return F, B


class _ModelCache:
    """(F, B, Q) of the constant-velocity model per step length in µs, built once.

    Fixes come at a few distinct intervals (the camera period, the link's delays), so the
    matrices repeat; the arrays are read-only and are the very ones `_transition` builds.
    """

    MAX_ENTRIES = 256

    def __init__(self, accel_noise_m_s2: float) -> None:
        self.q = accel_noise_m_s2
        self._entries: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def get(self, dt_us: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = self._entries.get(dt_us)
        if e is None:
            F, B = _transition(dt_us * 1e-6)
            G = B  # white acceleration noise enters like the control input
            Q = G @ G.T * self.q**2
            for a in (F, B, Q):
                a.flags.writeable = False
            if len(self._entries) >= self.MAX_ENTRIES:
                self._entries.clear()
            e = self._entries[dt_us] = (F, B, Q)
        return e


class LatencyAwarePositionFilter:
    """Constant-velocity Kalman filter driven by the commanded acceleration."""

    def __init__(self, accel_noise_m_s2: float, measurement_noise_m: float,
                 commands: CommandHistory | None = None) -> None:
        self.q = accel_noise_m_s2
        self.commands = commands
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        kf.R = np.eye(3) * measurement_noise_m**2
        kf.P = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
        kf.inv = inv3  # filterpy's hook for the 3×3 inversion of S (a third of the cost)
        self.kf = kf
        self.t_us: int | None = None
        self.rejected_old = 0
        self.fixes = 0
        self._model = _ModelCache(accel_noise_m_s2)

    def update(self, exposure_us: int, position: tuple[float, float, float],
               accel_cmd: tuple[float, float, float] | None = None) -> bool:
        """Fold in a fix taken at `exposure_us`; False if it is older than the filter.

        The prediction since the previous exposure integrates `commands` (the history of
        commanded accelerations, `command_history.py`) when the filter has one and no
        `accel_cmd` is given; else `accel_cmd` as constant over the interval."""
        kf = self.kf
        if self.t_us is None:
            kf.x = np.array([*position, 0.0, 0.0, 0.0])
            self.t_us = exposure_us
            self.fixes += 1
            return True
        if exposure_us <= self.t_us:
            self.rejected_old += 1
            return False
        if self._model.q != self.q:  # the noise level was changed: rebuild the models
            self._model = _ModelCache(self.q)
        # The filter's own F, B, Q (set rather than passed: filterpy then skips its scalar
        # checks); the fix is already the 1-D z filterpy's reshape would make.
        kf.F, kf.B, kf.Q = self._model.get(exposure_us - self.t_us)
        if accel_cmd is None and self.commands is not None:
            kf.predict()
            dp, dv = self.commands.effect(self.t_us, exposure_us)
            kf.x = kf.x + np.array([*dp, *dv])
        else:
            kf.predict(u=np.asarray(accel_cmd if accel_cmd is not None else (0.0,) * 3))
        kf.update(np.array(position, dtype=float), H=kf.H)
        self.t_us = exposure_us
        self.fixes += 1
        return True

    def estimate_at(self, t_us: int, accel_cmd: tuple[float, float, float] | None = None
                    ) -> PositionEstimate:
        """The state extrapolated from the last exposure to `t_us` (with the command
        history, or a constant `accel_cmd`, as in `update`)."""
        assert self.t_us is not None, "no fix yet"
        F, B, _ = self._model.get(max(0, t_us - self.t_us))
        if accel_cmd is None and self.commands is not None:
            dp, dv = self.commands.effect(self.t_us, max(self.t_us, t_us))
            x = F @ self.kf.x + np.array([*dp, *dv])
        else:
            x = F @ self.kf.x + B @ np.asarray(accel_cmd if accel_cmd is not None else
                                               (0.0,) * 3)
        return PositionEstimate(t_us, (float(x[0]), float(x[1]), float(x[2])),
                                (float(x[3]), float(x[4]), float(x[5])))
