"""Seed 001's blocks of summary.json and timing.json.

summary.json: `case` (the `[ozawa]` section as flown, enough to rebuild the `IbvsCase`),
`flight` (how it ended and when), `outcome` (the measures of `firmware_sim.ozawa_outcomes` on
the whole 1 ms log: converged, convergence time, overshoot, residual, vibration, tilt), the
rates of its tasks, its counters and events, and the radio's blocks.
timing.json: the camera → command path — a frame's exposure to the first (τ1, τ2) of (56) on
its image terms — and the on-board computer's clock.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from firmware_sim.ingress_report import ingress_block
from firmware_sim.ozawa_outcomes import outcome
from firmware_sim.summary import radio_blocks
from firmware_sim.timing_report import dist, records_rate_hz
from protocol.rejections import merged
from protocol.scheduler import Scheduler

PATH = "camera exposure → first command of (56) on its terms (on board)"
RATE_TASKS = ("physics", "imu", "camera", "ibvs_law", "telemetry")


def outcome_block(vehicle: Any) -> dict:
    """The case's outcome, measured on the flight's own log (as the harness's), with the
    RMS of the horizontal and vertical position errors over the same tail and the last
    error (what a sweep's row shows in the hover's columns)."""
    log = vehicle.flight.log()
    if not len(log.t_s):
        return {"converged": False}
    o = dataclasses.asdict(outcome(log, vehicle.case))
    o["converged"] = o["convergence_s"] is not None
    e = log.position_error_m
    tail = e[log.t_s >= o["t_tail_s"]]
    o["rms_xy_tail_m"] = float(np.sqrt(np.mean(np.sum(tail[:, :2] ** 2, axis=1))))
    o["rms_z_tail_m"] = float(np.sqrt(np.mean(tail[:, 2] ** 2)))
    o["final_error_m"] = float(np.linalg.norm(e[-1]))
    return o


def summary_blocks(vehicle: Any, sched: Scheduler) -> dict:
    """summary.json's seed-001 blocks (module docstring)."""
    flight, radio, c = vehicle.flight, vehicle.radio, vehicle.flight.computer

    def rate(name: str) -> float:
        rec = sched.tasks[name].records if name in sched.tasks else None
        return records_rate_hz(rec) if rec is not None else 0.0

    ledgers = [radio.uplink_ledger, radio.unpaired_ledger]
    return {
        "position_source": vehicle.position_source,
        "setpoint_m": list(vehicle.case.goal.position_m),  # the goal pose (paper frame)
        "case": dataclasses.asdict(vehicle.case),
        "flight": {"ended": flight.outcome, "ended_at_s": vehicle.ended_at_s},
        "outcome": outcome_block(vehicle),
        "rates_hz": {name: rate(name) for name in RATE_TASKS},
        "counters": {"camera_frames": flight.camera.frames,
                     "frames_incomplete": flight.camera.frames_incomplete,
                     "frames_used": c.frames_used, "truth_rows": vehicle.probe.rows,
                     "uplink_messages": dict(radio.uplink_counts),
                     "uplink_internal_errors": radio.internal_errors},
        "events": vehicle.events.to_json(),
        "rejected": dict(sorted(merged(ledgers).items())),
        "ingress": ingress_block(ledgers), "signing": radio.signing,
        **radio_blocks(vehicle),
    }


def _paths(vehicle: Any) -> np.ndarray:
    return np.asarray(vehicle.vision_paths, dtype=np.int64).reshape(-1, 2)


def timing_blocks(vehicle: Any, tasks: dict) -> dict:
    """timing.json's camera → command path and the on-board computer's clock."""
    a = _paths(vehicle)
    view = vehicle.flight.computer.clock
    t = tasks.get("ibvs_law", {})
    return {"end_to_end_ms": {"path": PATH, "total": dist((a[:, 1] - a[:, 0]) * 1e-3),
                              "stages": {}},
            "computers": {"ibvs": {"configured_offset_us": view.offset_us,
                                   "configured_drift_ppm": view.drift_ppm,
                                   "measured_drift_ppm": t.get("rate_error_ppm"),
                                   "measured_from": "ibvs_law"}}}


def timing_arrays(vehicle: Any) -> dict[str, np.ndarray]:
    """timing_samples.npz's camera → command samples."""
    a = _paths(vehicle)
    return {"end_to_end_us/total": a[:, 1] - a[:, 0]} if len(a) else {}
