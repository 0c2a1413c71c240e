"""Fly a list of in-process sessions on the sweep machinery (dask LocalCluster, one worker per
core) and hand back their `runs.csv` rows — shared by the flight benchmarks."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tools.sweep import dask_client, evaluate  # noqa: E402
from tools.sweep_run import RunSpec  # noqa: E402


def fly(cases: list[tuple[str, int, list[str]]], duration_s: float = 30.0,
        workers: int | None = None, label: str = "flights") -> list[dict[str, Any]]:
    """One row per (name, seed, overrides), in order."""
    specs = [RunSpec(f"{name}-s{seed}", (), seed, duration_s, tuple(overrides))
             for name, seed, overrides in cases]
    with dask_client(None, workers) as client:
        return evaluate(specs, client, progress=True, label=label)


def within_hover_bounds(row: dict[str, Any], xy: float = 0.03, z: float = 0.03,
                        tilt: float = 5.0) -> bool:
    """The paper hover's acceptance bounds (and not diverged)."""
    return (not row["crashed"] and row["rms_xy_m"] <= xy and row["rms_z_m"] <= z
            and row["max_tilt_deg"] <= tilt)
