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
from firmware_sim.summary import radio_blocks
from firmware_sim.timing_report import dist, records_rate_hz
from protocol.rejections import merged
from protocol.scheduler import Scheduler

#: The camera → command path's stages (timing.json `end_to_end_ms.stages`, in order).
QUAD_STAGES = ("image_processing", "wait_for_control_period", "period_execution")
PATH = "camera exposure → motor commands (on board)"
RATE_TASKS = ("physics", "imu", "altimeter", "camera", "control_loop", "telemetry")


def _nis(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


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
                "updates": {k: len(v) for k, v in c.nis.items()}},
        "rates_hz": {name: rate(name) for name in RATE_TASKS},
        "counters": {"camera_frames": vehicle.camera.frames,
                     "target_not_in_view": vehicle.camera.not_in_view,
                     "altimeter_out_of_range": vehicle.altimeter.out_of_range,
                     "control_periods": c.periods,
                     "uplink_messages": dict(radio.uplink_counts),
                     "uplink_internal_errors": radio.internal_errors},
        "events": vehicle.events.to_json(),
        "armed_at_end": True,
        "rejected": dict(sorted(merged(ledgers).items())),
        "ingress": ingress_block(ledgers), "signing": radio.signing,
        **radio_blocks(vehicle),
    }


def _paths(vehicle: Any) -> np.ndarray:
    return np.asarray(vehicle.computer.vision_paths, dtype=np.int64).reshape(-1, 4)


def timing_blocks(vehicle: Any, tasks: dict) -> dict:
    """timing.json's camera → command path and the on-board computer's clock."""
    a = _paths(vehicle)
    ms = 1e-3
    stages = {name: dist(np.diff(a, axis=1)[:, i] * ms) for i, name in enumerate(QUAD_STAGES)} \
        if len(a) else {}
    view = vehicle.board_clock
    t = tasks.get("control_loop", {})
    return {"end_to_end_ms": {"path": PATH, "stages": stages,
                              "total": dist((a[:, 3] - a[:, 0]) * ms if len(a) else [])},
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


