"""What a session writes into its directory, so that a rerun into the same one starts clean.

`sitl run --out DIR` may be pointed at a directory of an earlier session (`runs/latest` is,
every time): a stale `status.json` would open the live view on the previous run's last
screen, a stale `groundstation.json` or plot would be mixed into this run's report. So
every file a session (or `sitl report --plots`, `groundstation replay`) writes is removed
first — by name: DIR itself may hold anything else (`--out .`), which is left alone; a
`frames/` recording only if it is ours (it has `meta.json`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

SESSION_FILES = (
    "summary.json", "timing.json", "timing_samples.npz", "truth.csv", "fixes.csv", "ekf.csv",
    "image_points.csv",
    "modem.tlog", "calibration.yaml", "vehicle.log", "groundstation.log",
    "groundstation.json", "status.json", "status.tmp", "replay.csv",
    # the per-computer topology (tools/per_computer.py)
    "plant.json", "mcu1.json", "mcu2.json", "plant.log", "mcu1.log", "mcu2.log",
    "wires.json", "exposure_truth.npz", "imu_truth.npz", "attitude_estimates.npz",
    *(f"{stem}_{role}.{ext}" for role in ("plant", "mcu1", "mcu2")
      for stem, ext in (("timing", "json"), ("timing_samples", "npz"))),
    # sitl report --plots
    "release_error.png", "link_latency.png", "latency_decomposition.png",
    "flight_attitude.png", "flight_position.png", "flight_velocity.png",
    "flight_lateral_control.png", "flight_altitude.png", "flight_pwm.png",
    "tracking.png", "ekf_states.png", "ozawa_panels.png",
)


def clear_session_dir(out: Path) -> list[str]:
    """Remove what an earlier session left in `out`; returns the names removed."""
    removed = []
    for name in SESSION_FILES:
        p = out / name
        if p.is_file():
            p.unlink()
            removed.append(name)
    for p in out.glob("groundstation-*.log"):  # tools/split_session.py's stations
        p.unlink()
        removed.append(p.name)
    frames = out / "frames"
    if (frames / "meta.json").is_file():
        shutil.rmtree(frames)
        removed.append("frames/")
    return removed


def written_files(out: Path) -> list[str]:
    """The session files present in `out` (for the `written:` line)."""
    names = [n for n in SESSION_FILES if (out / n).is_file() and n not in (
        "status.tmp",)]
    if (out / "frames" / "meta.json").is_file():
        names.append("frames/")
    return names
