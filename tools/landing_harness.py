"""Run one seed-003 closed-loop landing from its config file; return its time series.

    python -m tools.landing_harness --config configs/landing.toml [--noise-px 1] [--seed 2]

Everything runs on one `protocol.scheduler.Scheduler` with a `SimClock`: the landing
vehicle's parts (`firmware_sim.landing_vehicle`) and the ground station's pad vision
(`groundstation.landing_station`), joined by the video link (camera → ground PC) and the
modem (ground PC → vehicle, LANDING_TARGET by pymavlink). The run ends at touchdown (plus
`settle_s`), at divergence (the vehicle more than `diverged_m` from the pad, or tilted past
60°) or at `[session] duration_s`. Deterministic: the same config and seed repeat bit for bit.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from firmware_sim.landing_config import LandingConfig, LandingConfigError, load_landing_config
from firmware_sim.landing_vehicle import LandingVehicle, link_config
from firmware_sim.parts.quadrotor_plant import Touchdown
from groundstation.landing_station import LandingGroundStation
from groundstation.landing_vision import PadVision, PadVisionParams
from protocol.clock import SimClock
from protocol.link import Link
from protocol.scheduler import PRIO_LOG, Scheduler

DIVERGED_M = 10.0
DIVERGED_TILT_RAD = math.radians(60.0)


@dataclass
class LandingResult:
    """A landing's outcome and its time series (session s; pad frame NED, m, m/s, rad)."""

    touchdown: Touchdown | None
    diverged: bool
    reason: str
    t: np.ndarray  # truth at the log rate
    position: np.ndarray  # (n, 3)
    velocity: np.ndarray
    euler: np.ndarray  # (φ, θ, ψ)
    estimate: np.ndarray  # (m, 7): t, p̂ (3), ṗ̂ (3) at the controller's releases
    reference: np.ndarray  # (m, 4): t, p_d (3)
    fixes: np.ndarray  # (k, 7): exposure s, arrival s at the vehicle… see `fix_errors`
    fix_truth: np.ndarray  # (k, 3): the true position at each fix's exposure
    used: np.ndarray  # (j, 4): exposure s, the position the vehicle made of the fix (3)
    used_truth: np.ndarray  # (j, 3): the true position at those exposures
    stats: dict = field(default_factory=dict)

    @property
    def touchdown_error_m(self) -> float:
        """Horizontal distance of the touchdown point from the pad centre."""
        if self.touchdown is None:
            return math.nan
        x, y, _ = self.touchdown.position_ned_m
        return math.hypot(x, y)

    @property
    def touchdown_speed_m_s(self) -> float:
        return math.nan if self.touchdown is None else self.touchdown.vertical_speed_m_s

    def summary(self) -> dict:
        return dict(touchdown_error_m=self.touchdown_error_m,
                    touchdown_speed_m_s=self.touchdown_speed_m_s,
                    touchdown_t_s=None if self.touchdown is None else self.touchdown.t_us * 1e-6,
                    diverged=self.diverged, reason=self.reason, **self.stats)


def run_landing(cfg: LandingConfig, log_rate_hz: float = 50.0, settle_s: float = 0.5
                ) -> LandingResult:
    """Fly the landing of `cfg` (module notes)."""
    clock = SimClock()
    sched = Scheduler(clock)
    veh, vision, modem, gcs, fix_truth = _build(cfg, sched)
    log: dict[str, list] = {"t": [], "pos": [], "vel": [], "eul": []}
    state = {"end_us": int(round(cfg.session.duration_s * 1e6)), "diverged": False,
             "reason": "duration reached without touchdown"}
    _fly(veh, sched, clock, log, state, log_rate_hz, int(round(settle_s * 1e6)))
    td = veh.plant.touchdown
    if td is None and not state["diverged"]:
        state["diverged"] = True  # never came down: counted as not landed
    prog = veh.program
    est = np.array([(r[0] * 1e-6, *r[1:7]) for r in prog.log]) if prog.log else np.zeros((0, 7))
    ref = np.array([(r[0] * 1e-6, *r[7:10]) for r in prog.log]) if prog.log else np.zeros((0, 4))
    used = np.array([(r[0] * 1e-6, *r[1:4]) for r in prog.fix_log]) if prog.fix_log \
        else np.zeros((0, 4))
    used_truth = np.array([fix_truth[r[0]] for r in prog.fix_log]) if prog.fix_log \
        else np.zeros((0, 3))
    fixes = np.array([(s[1] * 1e-6, s[0] * 1e-6, *s[2]) for s in gcs.sent]) \
        if gcs.sent else np.zeros((0, 5))
    truth = np.array([fix_truth[s[1]] for s in gcs.sent]) if gcs.sent else np.zeros((0, 3))
    stats = _stats(cfg, veh, vision, modem, fixes, td)
    return LandingResult(touchdown=td, diverged=bool(state["diverged"]), reason=state["reason"],
                         t=np.array(log["t"]), position=np.array(log["pos"]),
                         velocity=np.array(log["vel"]), euler=np.array(log["eul"]),
                         estimate=est, reference=ref, fixes=fixes, fix_truth=truth, used=used,
                         used_truth=used_truth, stats=stats)


def _build(cfg: LandingConfig, sched: Scheduler) -> tuple:
    """The vehicle, the station's pad vision, the modem and the station on `sched`, and the
    truth at each exposure (filled as the camera exposes)."""
    holder: dict = {}

    def frame_sink(exposure_us: int, arrival_us: int, image: np.ndarray) -> None:
        holder["gcs"].on_frame(exposure_us, arrival_us, image)

    veh = LandingVehicle(cfg, sched, frame_sink)
    vision = PadVision(PadVisionParams(K=veh.camera_K, R_BC=veh.R_BC,
                                       d0_m=cfg.landing.reference_height_m, pad=veh.scene.pad,
                                       correspondence_noise_px=cfg.noise.correspondence_px,
                                       velocity_noise_px_s=cfg.noise.image_velocity_px_s,
                                       seed=cfg.session.seed), veh.reference_image())
    modem = Link("modem", link_config(cfg.modem), cfg.session.seed)
    gcs = LandingGroundStation(vision, modem, sched, veh.uplink, cfg.groundstation.processing_us)
    holder["gcs"] = gcs
    fix_truth: dict[int, tuple[float, float, float]] = {}
    veh.camera.on_exposure = lambda t_us: fix_truth.__setitem__(t_us, tuple(veh.quad.x[0:3]))
    sched.add_table(veh.task_table())
    return veh, vision, modem, gcs, fix_truth


def _fly(veh: LandingVehicle, sched: Scheduler, clock: SimClock, log: dict, state: dict,
         log_rate_hz: float, settle_us: int) -> None:
    """Run to touchdown + settle, divergence or the duration, logging the truth."""

    def record(t_us: int) -> None:
        q = veh.quad
        log["t"].append(t_us * 1e-6)
        log["pos"].append(tuple(q.x[0:3]))
        log["vel"].append(q.velocity_ned())
        log["eul"].append(tuple(q.x[6:9]))
        td = veh.plant.touchdown
        if td is not None and state["reason"].startswith("duration"):
            state["reason"] = "touchdown"
            state["end_us"] = min(state["end_us"], td.t_us + settle_us)
        tilt = math.acos(max(-1.0, min(1.0, math.cos(q.x[6]) * math.cos(q.x[7]))))
        if td is None and (math.dist(q.x[0:3], (0.0, 0.0, 0.0)) > DIVERGED_M
                           or tilt > DIVERGED_TILT_RAD):
            state["diverged"] = True
            state["reason"] = "diverged"
            sched.stop()

    sched.add_periodic("log", int(round(1e6 / log_rate_hz)), record, priority=PRIO_LOG,
                       record=False, computer="probe")
    try:
        while not sched.stopped and clock.now_us() < state["end_us"]:
            sched.run_until(min(state["end_us"], clock.now_us() + 100_000))
    except ValueError as exc:  # the plant's Euler singularity: a flip
        state["diverged"] = True
        state["reason"] = f"diverged ({exc})"


def _stats(cfg: LandingConfig, veh: LandingVehicle, vision: PadVision, modem: Link,
           fixes: np.ndarray, td: Touchdown | None) -> dict:
    """The run's counters, and the filter's own prediction of the horizontal error at
    touchdown: its covariance at the last measurement carried over the blind descent
    (F P Fᵀ + Q)."""
    prog = veh.program
    lat = modem.latencies_us()
    f = prog.filter
    sigma_td = None
    if td is not None and f.t_us is not None:
        from firmware_sim.estimation.pad_landing_filter import _transition
        step_us = int(round(1e6 / cfg.pad_camera.rate_hz))  # the cadence the filter ran at
        P = np.array(f.kf.P)
        F, Q = _transition(step_us * 1e-6, f.p.accel_noise_m_s2, f.p.bias_walk_m_s2)
        for _ in range(max(0, (td.t_us - f.t_us) // step_us)):
            P = F @ P @ F.T + Q
        sigma_td = float(math.sqrt(P[0, 0] + P[1, 1]))
    vs = vision.stats
    return dict(frames=vs.frames, fixes=vs.fixes, velocities=vs.velocities,
                not_found=vs.not_found, degenerate=vs.degenerate,
                filter_fixes=prog.filter.fixes, filter_velocities=prog.filter.velocities,
                filter_gated=prog.filter.gated, bad_messages=prog.bad_messages,
                modem_latency_ms_median=float(np.median(lat)) * 1e-3 if len(lat) else None,
                last_fix_height_m=float(-fixes[-1, 4]) if len(fixes) else None,
                filter_last_update_s=None if f.t_us is None else f.t_us * 1e-6,
                filter_sigma_touchdown_m=sigma_td)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="configs/landing.toml")
    ap.add_argument("--noise-px", type=float, default=None,
                    help="σ on correspondences (px) and image velocities (px/s)")
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args(argv)
    try:
        cfg = load_landing_config(args.config)
        if args.noise_px is not None:
            if not (math.isfinite(args.noise_px) and args.noise_px >= 0):
                raise LandingConfigError(f"--noise-px must be ≥ 0, got {args.noise_px}")
            cfg = cfg.with_noise(args.noise_px, args.seed)
        elif args.seed is not None:
            cfg = cfg.with_noise(cfg.noise.correspondence_px, args.seed)
    except LandingConfigError as exc:
        print(f"landing_harness: {exc}", file=sys.stderr)
        return 2
    res = run_landing(cfg)
    out = res.summary()
    if res.touchdown is not None:
        out["touchdown"] = asdict(res.touchdown)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
