"""Vision's error against truth when the fixes and the truth live in different processes.

In one process the session probe scores each fix MCU2 flies on against the true position at
its exposure (`SessionProbe._score_fix`). In the per-computer topology the plant's process
holds the truth and MCU2's the fixes, so the plant keeps every exposure's true position
(`exposure_truth.npz`) and the supervisor scores `fixes.csv` (the positions MCU2 flew on,
in the order it flew on them, at full precision) against it — the same distances, appended
in the same order to the same statistics, so the figures equal the in-process session's.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from protocol.stats import FoldingFloats

EXPOSURE_TRUTH = "exposure_truth.npz"


def write_exposure_truth(path: Path, log: list[tuple[int, float, float, float]]) -> None:
    """The plant's exposures: `t_us` (int64) and `pos_m` (n × 3) of each."""
    a = np.asarray(log, dtype=float).reshape(-1, 4)
    np.savez(path, t_us=np.asarray([r[0] for r in log], dtype=np.int64), pos_m=a[:, 1:])


def vision_errors(fixes_csv: Path, exposure_truth: Path) -> dict[str, Any]:
    """`summary.json`'s vision error figures (`rms_error_m`, `p99_error_m`) of the fixes in
    `fixes_csv` against the exposures' truth (a stereo session's: each exposure scored
    once, at the first fix of it MCU2 flew on, as the probe does)."""
    with np.load(exposure_truth) as z:
        truth = {int(t): tuple(p) for t, p in zip(z["t_us"], z["pos_m"].tolist(),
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
