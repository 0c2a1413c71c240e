"""The quadrotor's blocks of summary.json and timing.json.

summary.json: `tracking` (the horizontal error to the target after convergence, on truth),
`ekf` (ANEES after convergence, the mean NIS of each sensor and the update counts),
`target` (the robot's motion), the rates of its tasks, its counters and events, and the
radio's blocks the octorotor has too (ingress ledgers, links, modem, latencies).
timing.json: the camera → estimate → command path — exposure, measurement ready (on-board
image processing), folded into the EKF at the control period that starts, motor commands
written — per stage, and the on-board computer's clock.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from firmware_sim.ingress_report import ingress_block
from firmware_sim.quadrotor.onboard import vision_path_series
from firmware_sim.summary import radio_blocks
from firmware_sim.timing_report import dist, records_rate_hz
from protocol.rejections import merged
from protocol.scheduler import Scheduler
from protocol.stats import FoldingFloats, FoldingRows, dist_from_hist

#: The camera → command path's stages (timing.json `end_to_end_ms.stages`, in order).
QUAD_STAGES = ("image_processing", "wait_for_control_period", "period_execution")
PATH = "camera exposure → motor commands (on board)"
RATE_TASKS = ("physics", "imu", "altimeter", "camera", "control_loop", "telemetry")


def _nis(values: FoldingFloats) -> float | None:
    f = values.figures()
    return f["mean"] if f["n"] else None


def summary_blocks(vehicle: Any, sched: Scheduler) -> dict:
    """summary.json's quadrotor blocks (module docstring)."""
    qc, c, probe, radio = vehicle.qc, vehicle.computer, vehicle.probe, vehicle.radio

    def rate(name: str) -> float:
        rec = sched.tasks[name].records if name in sched.tasks else None
        return records_rate_hz(rec) if rec is not None else 0.0

    t = qc.target
    ledgers = [radio.uplink_ledger, radio.unpaired_ledger]
    return {
        "setpoint_m": list(qc.control.setpoint_m),  # p_d = vehicle − target (v1, NED)
        "position_source": vehicle.position_source,
        "airframe": qc.airframe,
        "target": {"path": t.path, "speed_m_s": t.speed_m_s, "radius_m": t.radius_m},
        "estimator": qc.ekf.estimator,
        "tracking": probe.figures(),
        "ekf": {**probe.ekf_figures(),
                "nis_mean": {k: _nis(v) for k, v in c.nis.items()},
                "updates": {k: v.figures()["n"] for k, v in c.nis.items()}},
        "rates_hz": {name: rate(name) for name in RATE_TASKS},
        "counters": {"camera_frames": vehicle.camera.frames,
                     "target_not_in_view": vehicle.camera.not_in_view,
                     "altimeter_out_of_range": vehicle.altimeter.out_of_range,
                     "control_periods": c.periods,
                     "uplink_messages": dict(radio.uplink_counts),
                     "uplink_internal_errors": radio.internal_errors},
        "events": vehicle.events.to_json(),
        "rejected": dict(sorted(merged(ledgers).items())),
        "ingress": ingress_block(ledgers), "signing": radio.signing,
        **radio_blocks(vehicle),
    }


def _paths(vehicle: Any) -> np.ndarray:
    """The raw (unfolded) camera → command rows."""
    return np.asarray(vehicle.computer.vision_paths, dtype=np.int64).reshape(-1, 4)


def end_to_end(paths: FoldingRows) -> dict:
    """timing.json's `end_to_end_ms`: per stage and in total, from every row (folded or raw)."""
    if paths.folded is not None:
        hs = paths.histograms()
        return {"path": PATH, "total": dist_from_hist(hs[3], 1e-3),
                "stages": {n: dist_from_hist(h, 1e-3)
                           for n, h in zip(QUAD_STAGES, hs[:3], strict=True)}}
    a = np.asarray(paths, dtype=np.int64).reshape(-1, 4)
    series = vision_path_series(a)
    return {"path": PATH, "total": dist(series[3] * 1e-3),
            "stages": {n: dist(v * 1e-3) for n, v in zip(QUAD_STAGES, series[:3],
                                                           strict=True)} if len(a) else {}}


def timing_blocks(vehicle: Any, tasks: dict) -> dict:
    """timing.json's camera → command path and the on-board computer's clock."""
    view = vehicle.board_clock
    t = tasks.get("control_loop", {})
    return {"end_to_end_ms": end_to_end(vehicle.computer.vision_paths),
            "computers": {"onboard": {"configured_offset_us": view.offset_us,
                                      "configured_drift_ppm": view.drift_ppm,
                                      "measured_drift_ppm": t.get("rate_error_ppm"),
                                      "measured_from": "control_loop"}}}


def timing_arrays(vehicle: Any) -> dict[str, np.ndarray]:
    """timing_samples.npz's camera → command samples (with their stage names)."""
    a = _paths(vehicle)
    if not len(a):
        return {}
    return {"end_to_end_us/stages": np.diff(a, axis=1),
            "end_to_end_us/total": a[:, 3] - a[:, 0],
            "end_to_end_us/stage_names": np.array(QUAD_STAGES)}


