"""The vehicle's side of `summary.json` and `timing.json`, in every mode.

The vehicle owns the session clock and the records (its scheduler's releases, its links, the
session probe's truth and scoring, its ingress ledgers), so it writes these in every mode: the
in-process session and the vehicle process alike. What the ground station knows (vision's
frames and processing time, its ingresses, its modem sender) is merged in by whoever runs the
station (`tools.session.merge_station`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.ingress_report import ingress_block, vehicle_ledgers
from firmware_sim.timing_report import build_timing, records_rate_hz, timing_samples
from firmware_sim.vehicle_config import VehicleConfig
from protocol.rejections import merged
from protocol.scheduler import Scheduler


def latency_stats_ms(lat_us: np.ndarray) -> dict:
    """mean, p50, p99, max of latencies given in µs, in ms (None when empty)."""
    if len(lat_us) == 0:
        return {"mean": None, "p50": None, "p99": None, "max": None}
    ms = lat_us / 1000.0
    return {"mean": float(ms.mean()), "p50": float(np.percentile(ms, 50)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def rejection_blocks(vehicle: Any) -> dict:
    """summary.json's ``rejected{"<ingress>.<cause>": n}`` (protocol/rejections.py),
    ``ingress{name: {inputs, accepted, rejected}}`` and whether uplink signing was on.

    ``mcu2_filter.too_old`` is not an ingress: a fix that passed the checks but is older than
    the position filter's time (out of order) and was not folded in.
    """
    ledgers = vehicle_ledgers(vehicle)
    rejected = merged(ledgers)
    if vehicle.mcu2.filter.rejected_old:
        rejected["mcu2_filter.too_old"] = vehicle.mcu2.filter.rejected_old
    return {"rejected": dict(sorted(rejected.items())), "ingress": ingress_block(ledgers),
            "signing": vehicle.radio.signing}


def modem_block(vehicle: Any) -> dict:
    """summary.json / timing.json ``modem``: the two ends' transmit queues per class —
    frames and bytes offered / sent / dropped by cause, queueing delay p50/p99
    (`protocol.modem_sender.ModemSender.report`) — and the downlink's telemetry budget.
    ``up`` is the ground station's (None until a station's report is merged in). A vehicle
    without MCU2's radio (seed 003's landing) has no queues: both None."""
    if getattr(vehicle, "radio", None) is None:
        return {"up": None, "down": None}
    return {"up": None, "down": vehicle.radio.downlink_queue.report(),
            "telemetry_plan": vehicle.radio.telemetry_plan.report()}


def _counters(vehicle: Any) -> dict:
    m1, m2, radio = vehicle.mcu1, vehicle.mcu2, vehicle.radio
    return {
        "imu_frames": m1.decoder.frames,
        "imu_crc_errors": m1.decoder.crc_errors,
        "imu_stale_releases": m1.stale_imu,
        "can_rejected": m1.can_rejected + m2.can_rejected,
        "position_fixes_used": m2.used_fixes,
        "position_fixes_too_old": m2.filter.rejected_old,
        "uplink_messages": dict(radio.uplink_counts),
        "uplink_internal_errors": radio.internal_errors,
        "imu_implausible": m1.imu_fs.implausible,
    }


def _rates(vehicle: Any, sched: Scheduler) -> dict:
    """Achieved release rates (Hz) of the tasks a summary reports."""
    def rate(name: str) -> float:
        rec = sched.tasks[name].records
        return records_rate_hz(rec) if rec is not None else 0.0

    rates = {name: rate(name) for name in ("physics", "imu", "attitude_loop", "lateral_loop")}
    source = "position_source" if vehicle.position_source == "ideal" else "camera"
    rates["position_source"] = rate(source)
    for name in ("camera", "vision"):
        if name in sched.tasks and vehicle.position_source == "stereo":
            rates[name] = rate(name)
    return rates


def vehicle_summary(mode: str, cfg: VehicleConfig, vehicle: Any, sched: Scheduler,
                    wall_s: float, ended: dict | None = None) -> dict:
    """summary.json from the vehicle's records (the station's report merged in later): the
    session's header, then the blocks of the vehicle's kind (`summary_blocks`).

    `ended`: how the session ended (`StopRequest.summary_block`: "completed" or
    "interrupted", by what, and the planned duration; `sim_time_s` is the time reached)."""
    # Session time flown = the plant's own time: on a wall clock the clock reads a little
    # more by the time the summary is built.
    sim = vehicle.plant.t_us / 1e6
    out: dict = {
        "mode": mode,
        "seed": cfg.session.seed,
        "sim_time_s": sim,
        "wall_time_s": wall_s,
        "real_time_factor": sim / wall_s if wall_s > 0 else math.inf,
        **(ended or {"ended": "completed", "planned_duration_s": cfg.session.duration_s}),
    }
    out.update(vehicle.summary_blocks(sched))
    return out


def radio_blocks(vehicle: Any) -> dict:
    """The blocks of any vehicle with MCU2's radio: its links, the modem's queues and
    latencies."""
    radio = vehicle.radio
    return {
        "links": {name: {"sent": lk.stats.sent, "delivered": lk.stats.delivered,
                         "lost": lk.stats.lost, "duplicated": lk.stats.duplicated,
                         "bytes": lk.stats.bytes, "overflow": lk.stats.overflow}
                  for name, lk in vehicle.links.items()},
        "modem": modem_block(vehicle),
        "latency_ms": {"modem": latency_stats_ms(radio.modem_up.latencies_us()),
                       "modem_down": latency_stats_ms(radio.modem_down.latencies_us())},
    }


def octorotor_blocks(cfg: VehicleConfig, vehicle: Any, sched: Scheduler) -> dict:
    """The octorotor's blocks of summary.json: hover, attitude, plant, rates, counters,
    events, ingresses, links, modem and (stereo) vision."""
    out: dict = {
        "setpoint_m": list(cfg.scenario.setpoint_m),
        "position_source": vehicle.position_source,
        "hover": vehicle.probe.truth.hover.figures(),  # accumulated row by row
        # MCU1's attitude estimate against truth at each IMU sample it used (deg, per axis).
        "attitude_error_deg": vehicle.probe.attitude_errors.figures(180.0 / math.pi),
        # How the true airframe differs from the MCUs' nominal model ([plant]).
        "plant": vehicle.airframe.deviations(cfg.vehicle),
        "rates_hz": _rates(vehicle, sched),
        "counters": _counters(vehicle),
        # Failsafe transitions in order: {time_s, source, cause, action[, detection_latency_s]}
        # (docs/failsafes.md); empty when nothing failed.
        "events": vehicle.events.to_json(),
        "armed_at_end": vehicle.mcu1.armed,
        **rejection_blocks(vehicle),
        **radio_blocks(vehicle),
    }
    if vehicle.position_source == "stereo":
        err = vehicle.probe.vision_errors.figures()  # every fix's error, folded or raw
        out["vision"] = {"frames": None, "located": None, "not_found": {},
                         "processing_ms": None, "rms_error_m": err["rms"],
                         "p99_error_m": err["p99"]}
    return out


def write_timing(out: Path, mode: str, cfg: VehicleConfig, vehicle: Any, sched: Scheduler,
                 modem: dict | None = None, process: dict | None = None,
                 extra_samples: dict[str, np.ndarray] | None = None) -> dict:
    """Write DIR/timing.json (`firmware_sim.timing_report`) and DIR/timing_samples.npz;
    returns the former. `modem`: the summary's ``modem`` block (the transmit queues);
    `process`: the real-time policy the process got (`per_computer.*.process`);
    `extra_samples`: more arrays for the npz (e.g. the GC passes)."""
    timing = build_timing(mode, cfg, vehicle, sched, process)
    timing["modem"] = modem if modem is not None else modem_block(vehicle)
    with open(out / "timing.json", "w", encoding="utf-8") as f:
        json.dump(timing, f, indent=2)
        f.write("\n")
    np.savez_compressed(out / "timing_samples.npz", **timing_samples(vehicle, sched),
                        **(extra_samples or {}))
    return timing


def write_summary(out: Path, summary: dict) -> None:
    with open(out / "summary.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
