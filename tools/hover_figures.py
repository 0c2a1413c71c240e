"""The hover figures of a flight, on ground truth (the `summary.json` `hover` block)."""

from __future__ import annotations

import math

import numpy as np


def hover_figures(t_s: np.ndarray, pos: np.ndarray, euler: np.ndarray,
                  setpoint: tuple[float, float, float], settle_window_s: float,
                  tolerance_m: float) -> dict:
    """rms_xy/rms_z after the settle window, settle time, max tilt, final position.

    settle_time_s: the first time after which the 3-D position error stays within
    `tolerance_m` to the end of the flight (None if it never does). max_tilt_deg: the largest
    angle between body z and vertical over the whole flight, acos(cos θ cos φ).
    """
    err = pos - np.asarray(setpoint)
    win = t_s >= settle_window_s
    if not win.any():
        win = np.ones_like(t_s, dtype=bool)
    rms_xy = float(np.sqrt(np.mean(err[win, 0] ** 2 + err[win, 1] ** 2)))
    rms_z = float(np.sqrt(np.mean(err[win, 2] ** 2)))
    dist = np.linalg.norm(err, axis=1)
    outside = np.nonzero(dist > tolerance_m)[0]
    if len(outside) == 0:
        settle = float(t_s[0])
    elif outside[-1] == len(t_s) - 1:
        settle = None
    else:
        settle = float(t_s[outside[-1] + 1])
    tilt = np.degrees(np.arccos(np.clip(np.cos(euler[:, 1]) * np.cos(euler[:, 2]), -1, 1)))
    final = [float(v) for v in pos[-1]]
    return {
        "settle_time_s": settle,
        "rms_xy_m": rms_xy,
        "rms_z_m": rms_z,
        "max_tilt_deg": float(np.max(tilt)) if len(tilt) else math.nan,
        "final_position_m": final,
    }
