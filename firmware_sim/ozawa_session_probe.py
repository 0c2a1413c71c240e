"""The files of a seed-001 session (`[vehicle] kind = "ozawa"`): the flight as the paper plots it.

The flight's own observer (`firmware_sim.parts.ibvs_probe.IbvsProbe`) keeps every control
period in memory — summary.json's outcome is measured on that, the harness's log — and this
part writes it down as the session goes, handed to the OS every 100 ms:

- `truth.csv` (`OZAWA_TRUTH_COLUMNS`, at `session.truth_rate_hz`): the pose in the paper's world
  frame (z up, landmarks' plane z = 0), Z–Y–X angles, the tilt, the held image-feature error
  Δs = (Δx_n, Δy_n, Δa_n, Δα) and the law's (τ1, τ2);
- `image_points.csv`: every frame's landmark pixels (u, v per landmark), as the camera saw them.

`session_log` reads both back as an `IbvsLog` (at the truth rate) for `sitl report --plots`.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_sim.csv_log import CsvLog
from firmware_sim.ozawa_config import Pose
from firmware_sim.parts.ibvs_probe import IbvsLog, IbvsProbe
from firmware_sim.session_probe import LOG_FLUSH_PERIOD_US
from protocol.scheduler import PRIO_LOG, TaskSpec

OZAWA_TRUTH_COLUMNS = ["t_s", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad",
                       "tilt_rad", "dx_n_m", "dy_n_m", "da_n_m", "dalpha_rad", "thrust_n",
                       "tau1_nm", "tau2_nm", "tau3_nm"]


def image_point_columns(n_landmarks: int) -> list[str]:
    return ["t_s", *(f"{c}{i}_px" for i in range(n_landmarks) for c in ("u", "v"))]


def is_ozawa_truth(path: Path) -> bool:
    """Is this truth.csv a seed-001 session's (its header)?"""
    try:
        with open(path, encoding="ascii") as f:
            return f.readline().strip().split(",") == OZAWA_TRUTH_COLUMNS
    except OSError:
        return False


class OzawaSessionProbe:
    """Writes the flight probe's rows at the truth rate and every frame (module docstring)."""

    def __init__(self, flight_probe: IbvsProbe, out_dir: Path | None, truth_rate_hz: float,
                 n_landmarks: int, flush: Callable[[], None]) -> None:
        self.flight_probe = flight_probe
        self.period_us = int(round(1e6 / truth_rate_hz))
        self.truth = CsvLog(out_dir / "truth.csv" if out_dir else None, OZAWA_TRUTH_COLUMNS)
        self.points = CsvLog(out_dir / "image_points.csv" if out_dir else None,
                           image_point_columns(n_landmarks))
        self._flush_radio = flush
        self.rows = 0
        self._last_t: float | None = None

    def task_table(self) -> list[TaskSpec]:
        """After the flight's probe at each instant (one priority level below it)."""
        return [TaskSpec("truth_log", self.record, self.period_us, priority=PRIO_LOG + 1,
                         computer="simulator", record=False),
                TaskSpec("log_flush", self.flush_task, LOG_FLUSH_PERIOD_US, priority=PRIO_LOG,
                         computer="simulator", record=False)]

    def record(self, t_us: int) -> None:
        row = self.flight_probe.latest()
        if row is None or row[0] == self._last_t:
            return  # no command yet, or the flight has ended
        self._last_t = row[0]  # (on a wall clock the probe's row is the latest, not now's)
        t, p, euler, tilt, ds, thrust, torque = row
        self.truth.row([t, *p, *euler, tilt, *ds, thrust, *torque])
        self.rows += 1

    def on_frame(self, t_us: int, uv: np.ndarray) -> None:
        self.points.row([t_us * 1e-6, *np.asarray(uv, dtype=float).ravel()])

    def flush_task(self, t_us: int) -> None:
        self.flush()

    def flush(self) -> None:
        self.truth.flush()
        self.points.flush()
        self._flush_radio()

    def close(self) -> None:
        self.truth.close()
        self.points.close()


def _read(path: Path) -> np.ndarray:
    with open(path, encoding="ascii", newline="") as f:
        rows = list(csv.reader(f))[1:]
    return np.array(rows, dtype=float) if rows else np.zeros((0, 1))


def session_log(dir_: Path, goal: Pose, outcome: str = "completed") -> IbvsLog:
    """A session's truth.csv and image_points.csv as an `IbvsLog` (at the truth rate)."""
    a = _read(dir_ / "truth.csv").reshape(-1, len(OZAWA_TRUTH_COLUMNS))
    f = _read(dir_ / "image_points.csv")
    uv = f[:, 1:].reshape(len(f), -1, 2) if f.size else np.zeros((0, 4, 2))
    return IbvsLog(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7], a[:, 8:12], a[:, 12], a[:, 13:16],
                   f[:, 0] if f.size else np.zeros(0), uv, goal, outcome, 0)
