"""Errors against truth when what is scored and the truth live in different processes.

In one process the session probe scores each fix MCU2 flies on against the true position at
its exposure (`SessionProbe._score_fix`) and each of MCU1's attitude estimates against the
true attitude at the IMU sample it used (`on_attitude_estimate`). In the per-computer
topology the plant's process holds the truth, MCU2's the fixes and MCU1's the estimates, so
each keeps its half — the plant every exposure's true position (`exposure_truth.npz`) and
every IMU sample's true attitude (`imu_truth.npz`), MCU1 every estimate with the session
time of its loop (`attitude_estimates.npz`), MCU2 `fixes.csv` (the positions it flew on, in
order, at full precision) — and the supervisor joins them: the same errors, appended in the
same order to the same statistics, so the figures equal the in-process session's.
"""

from __future__ import annotations

import csv
import math
from bisect import bisect_right
from pathlib import Path
from typing import Any

import numpy as np

from protocol.frames import wrap_pi
from protocol.stats import AxisErrors, FoldingFloats

EXPOSURE_TRUTH = "exposure_truth.npz"
IMU_TRUTH = "imu_truth.npz"
ATTITUDE_ESTIMATES = "attitude_estimates.npz"
#: Every file a computer leaves for the supervisor to score (and remove).
HALVES = (EXPOSURE_TRUTH, IMU_TRUTH, ATTITUDE_ESTIMATES)


def write_rows(path: Path, rows: list[tuple], times: int = 2) -> None:
    """`rows` of (int, …, int, float, …): the first `times` columns as int64 (`t`), the
    rest as float64 (`v`)."""
    t = np.asarray([r[:times] for r in rows], dtype=np.int64).reshape(-1, times)
    v = np.asarray([r[times:] for r in rows], dtype=float).reshape(len(rows), -1)
    np.savez(path, t=t, v=v)


def attitude_errors(imu_truth: Path, estimates: Path) -> dict[str, Any]:
    """`summary.json`'s `attitude_error_deg` (per axis rms and max) of MCU1's estimates
    against the true attitude of the IMU sample each used — only where that sample was the
    latest one the plant had taken by the loop's session time (the IMU task runs before a
    control task at the same instant), as the probe scores it in one process."""
    with np.load(imu_truth) as z:
        sample_us, stamp = z["t"][:, 0].tolist(), z["t"][:, 1].tolist()
        euler = z["v"].tolist()
    errors = AxisErrors(("psi", "theta", "phi"))
    with np.load(estimates) as z:
        for (loop_us, est_stamp), est in zip(z["t"].tolist(), z["v"].tolist(), strict=True):
            i = bisect_right(sample_us, loop_us) - 1
            if i >= 0 and stamp[i] == est_stamp:
                errors.add([wrap_pi(e - t) for e, t in zip(est, euler[i], strict=True)])
    return errors.figures(180.0 / math.pi)


def write_exposure_truth(path: Path, log: list[tuple[int, float, float, float]]) -> None:
    """The plant's exposures: `t` (n × 1 int64, t_us) and `v` (n × 3, true position m)."""
    write_rows(path, log, times=1)


def vision_errors(fixes_csv: Path, exposure_truth: Path) -> dict[str, Any]:
    """`summary.json`'s vision error figures (`rms_error_m`, `p99_error_m`) of the fixes in
    `fixes_csv` against the exposures' truth (a stereo session's: each exposure scored
    once, at the first fix of it MCU2 flew on, as the probe does)."""
    with np.load(exposure_truth) as z:
        truth = {t: tuple(p) for (t,), p in zip(z["t"].tolist(), z["v"].tolist(),
                                                 strict=True)}
    errors = FoldingFloats()
    with open(fixes_csv, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            pos = truth.pop(round(float(row["exposure_s"]) * 1e6), None)
            if pos is not None:
                errors.append(math.dist((float(row["x_m"]), float(row["y_m"]),
                                         float(row["z_m"])), pos))
    fig = errors.figures()
    return {"rms_error_m": fig["rms"], "p99_error_m": fig["p99"]}
