"""The measured properties of a seed-001 run that the paper's stated outcomes are about.

Each of Table 2's seven cases comes with a sentence in §6 (converges around 15 s; under-damped
and retarded; a residual limit cycle; a little slower; vibrations smaller than the image
noise; almost straight image errors). These are the numbers that decide them, computed from an
`IbvsLog` (of `tools.ibvs_harness` or of a session, `firmware_sim.ozawa_vehicle`) and used alike
by the tests, the figures, the session's summary.json and the variants benchmark (definitions in
docs/seed001_ibvs.md §7):

- convergence time: the first instant after which the position error stays below 1 cm and the
  yaw error below 0.5° to the end of the run (None if it does not);
- overshoot: how far the horizontal position passes the goal, along the initial horizontal
  error;
- residual: half the peak-to-peak of each position / attitude error over a tail window,
  the largest axis;
- vibration: the standard deviation of each position error axis over the tail, the largest;
- straightness of a path: its largest distance from the chord joining its ends, over the
  chord's length (0 for a straight segment).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sim.ozawa_config import IbvsCase
from firmware_sim.parts.ibvs_probe import IbvsLog

POSITION_TOL_M = 0.01
YAW_TOL_RAD = math.radians(0.5)


def settling_time(t: np.ndarray, ok: np.ndarray) -> float | None:
    """The first instant after which `ok` holds to the end (None if it does not at the end)."""
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


def convergence_time(log: IbvsLog, position_tol_m: float = POSITION_TOL_M,
                     yaw_tol_rad: float = YAW_TOL_RAD) -> float | None:
    """When |p − p*| < 1 cm and |θ3 − θ3*| < 0.5° for good (issue 15's criterion)."""
    ok = (np.linalg.norm(log.position_error_m, axis=1) < position_tol_m) \
        & (np.abs(log.orientation_error_rad[:, 2]) < yaw_tol_rad)
    return settling_time(log.t_s, ok)


def horizontal_settling_time(log: IbvsLog, tol_m: float = POSITION_TOL_M) -> float | None:
    """When the horizontal error |(Δx, Δy)| stays below `tol_m`."""
    return settling_time(log.t_s, np.linalg.norm(log.position_error_m[:, :2], axis=1) < tol_m)


def overshoot_m(log: IbvsLog) -> float:
    """The largest horizontal excursion past the goal, along the initial horizontal error."""
    e = log.position_error_m[:, :2]
    n0 = float(np.linalg.norm(e[0]))
    if n0 < 1e-9:
        return 0.0
    return float(max(0.0, -float(np.min(e @ (e[0] / n0)))))


def _tail(log: IbvsLog, t_from_s: float, t_to_s: float | None = None) -> np.ndarray:
    sel = log.t_s >= t_from_s
    if t_to_s is not None:
        sel &= log.t_s < t_to_s
    if not np.any(sel):
        raise ValueError(f"the run ({log.t_s[0]:.2f}–{log.t_s[-1]:.2f} s) has no sample in the "
                         f"window from {t_from_s} s")
    return sel


def residual_position_m(log: IbvsLog, t_from_s: float, t_to_s: float | None = None) -> float:
    """Half the peak-to-peak of the position error in [t_from, t_to), the largest axis."""
    e = log.position_error_m[_tail(log, t_from_s, t_to_s)]
    return float(np.max(np.ptp(e, axis=0)) / 2)


def residual_attitude_rad(log: IbvsLog, t_from_s: float, t_to_s: float | None = None) -> float:
    """Half the peak-to-peak of roll, pitch and yaw errors in [t_from, t_to), the largest."""
    e = log.orientation_error_rad[_tail(log, t_from_s, t_to_s)]
    return float(np.max(np.ptp(e, axis=0)) / 2)


def vibration_m(log: IbvsLog, t_from_s: float, t_to_s: float | None = None) -> float:
    """Standard deviation of the position error in [t_from, t_to), the largest axis."""
    e = log.position_error_m[_tail(log, t_from_s, t_to_s)]
    return float(np.max(np.std(e, axis=0)))


def straightness(path: np.ndarray) -> float:
    """max distance of the points of `path` (n, d) from its end-to-end chord / chord length."""
    p = np.asarray(path, dtype=float)
    chord = p[-1] - p[0]
    L = float(np.linalg.norm(chord))
    if L < 1e-12:
        raise ValueError("the path returns to its start: straightness is undefined")
    u = chord / L
    d = p - p[0]
    perp = d - np.outer(d @ u, u)
    return float(np.max(np.linalg.norm(perp, axis=1)) / L)


def frame_rows(log: IbvsLog) -> np.ndarray:
    """Indices of the control periods at which a frame arrived (its features took effect)."""
    return np.searchsorted(log.t_s, log.frame_t_s - 1e-9)


def smoothed(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over n samples (n odd), the ends averaged over what exists."""
    if n <= 1:
        return np.asarray(x, dtype=float)
    x = np.asarray(x, dtype=float)
    k = np.ones(n)
    num = np.apply_along_axis(lambda c: np.convolve(c, k, mode="same"), 0, x)
    den = np.convolve(np.ones(len(x)), k, mode="same")
    return num / den[:, None] if x.ndim == 2 else num / den


def feature_error_straightness(log: IbvsLog, smooth_frames: int = 1) -> float:
    """Straightness of the translational feature-error path (Δx_n, Δy_n, Δa_n), metres all,
    sampled at the frames (optionally a centred moving average over `smooth_frames`)."""
    path = log.ds[frame_rows(log)][:, :3]
    return straightness(smoothed(path, smooth_frames))


def image_point_straightness(log: IbvsLog) -> float:
    """The largest straightness of the landmarks' image trajectories (pixels)."""
    return max(straightness(log.frame_uv[:, i, :]) for i in range(log.frame_uv.shape[1]))


def max_off_axis_deg(log: IbvsLog, case: IbvsCase) -> float:
    """The largest angle between the optical axis and a landmark's ray over the frames: the
    half field of view a camera needs to keep every landmark in view."""
    cam = case.vision.camera
    cx = (cam.width - 1) / 2 if cam.cx is None else cam.cx
    cy = (cam.height - 1) / 2 if cam.cy is None else cam.cy
    uv = log.frame_uv.reshape(-1, 2)
    r = np.hypot((uv[:, 0] - cx) / cam.fx, (uv[:, 1] - cy) / cam.fy)
    return math.degrees(math.atan(float(np.max(r)))) if len(r) else float("nan")


@dataclass(frozen=True)
class CaseOutcome:
    """The properties of one run, as the README's and the docs' tables list them."""

    name: str
    completed: bool
    stop_reason: str
    t_end_s: float
    convergence_s: float | None
    horizontal_settling_s: float | None
    overshoot_mm: float
    residual_mm: float  # after t_tail_s
    residual_deg: float
    vibration_mm: float
    max_tilt_deg: float
    off_axis_deg: float
    t_tail_s: float

    def row(self) -> str:
        """One line of a Markdown table."""
        def fmt(v: float | None, spec: str = ".1f") -> str:
            return "—" if v is None else format(v, spec)
        status = "completed" if self.completed else self.stop_reason
        return (f"| {self.name} | {status} | {fmt(self.convergence_s)} | "
                f"{fmt(self.horizontal_settling_s)} | {self.overshoot_mm:.0f} | "
                f"{self.residual_mm:.2f} | {self.residual_deg:.3f} | {self.vibration_mm:.2f} | "
                f"{self.max_tilt_deg:.0f} | {self.off_axis_deg:.0f} |")


TABLE_HEADER = ("| run | outcome | conv. (s) | xy 1 cm (s) | overshoot (mm) | residual (mm) | "
                "residual (°) | vibration σ (mm) | max tilt (°) | off-axis (°) |\n"
                "|---|---|---|---|---|---|---|---|---|---|")


def outcome(log: IbvsLog, case: IbvsCase, t_tail_s: float | None = None) -> CaseOutcome:
    """All the properties of a run; the tail is the last third unless `t_tail_s` is given."""
    t_end = float(log.t_s[-1]) if len(log.t_s) else 0.0
    t_tail = t_tail_s if t_tail_s is not None else t_end * 2 / 3
    completed = log.outcome == "completed"
    have_tail = len(log.t_s) and t_end >= t_tail
    return CaseOutcome(
        name=case.name, completed=completed, stop_reason=log.outcome, t_end_s=t_end,
        convergence_s=convergence_time(log) if completed else None,
        horizontal_settling_s=horizontal_settling_time(log) if completed else None,
        overshoot_mm=1e3 * overshoot_m(log) if len(log.t_s) else float("nan"),
        residual_mm=1e3 * residual_position_m(log, t_tail) if have_tail else float("nan"),
        residual_deg=math.degrees(residual_attitude_rad(log, t_tail)) if have_tail
        else float("nan"),
        vibration_mm=1e3 * vibration_m(log, t_tail) if have_tail else float("nan"),
        max_tilt_deg=math.degrees(float(np.max(log.tilt_rad))) if len(log.t_s)
        else float("nan"),
        off_axis_deg=max_off_axis_deg(log, case), t_tail_s=t_tail)
