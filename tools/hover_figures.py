"""The hover figures of a flight, on ground truth (the `summary.json` `hover` block)."""

from __future__ import annotations

import math

import numpy as np


def hover_figures(t_s: np.ndarray, pos: np.ndarray, euler: np.ndarray,
                  setpoint: tuple[float, float, float], settle_window_s: float,
                  tolerance_m: float) -> dict:
    """rms_xy/rms_z after the settle window, settle time, max tilt, final position.

    rms_from_s: where the rms window starts — `settle_window_s`, or the first row when the
    flight is shorter than the window (the rms then includes the initial transient).

    settle_time_s: the first time after which the 3-D position error stays within
    `tolerance_m` to the end of the flight (None if it never does). max_tilt_deg: the largest
    angle between body z and vertical over the whole flight, acos(cos θ cos φ).
    """
    err = pos - np.asarray(setpoint)
    win = t_s >= settle_window_s
    rms_from = float(settle_window_s)
    if not win.any():  # shorter than the settle window: over the whole flight
        win = np.ones_like(t_s, dtype=bool)
        rms_from = float(t_s[0]) if len(t_s) else None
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
        "rms_from_s": rms_from,
        "settle_window_s": float(settle_window_s),
        "settle_tolerance_m": float(tolerance_m),
    }



def hover_note(hover: dict) -> str:
    """What a reader must know to read the hover figures, or "": a flight shorter than the
    settle window has its rms over the whole flight (the start transient included); a settle
    time of None means the aircraft was still outside the tolerance at the end."""
    notes = []
    start, window = hover.get("rms_from_s"), hover.get("settle_window_s")
    if start is not None and window is not None and start < window:
        notes.append(f"the flight is shorter than the {window:g} s settle window, so the rms "
                     "is over the whole flight, start transient included")
    tol = hover.get("settle_tolerance_m")
    if hover.get("settle_time_s") is None and tol is not None:
        notes.append(f"settle never: still more than {tol * 1000:.0f} mm from the setpoint "
                     "at the end")
    return "; ".join(notes)
