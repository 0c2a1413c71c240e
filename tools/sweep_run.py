"""One run of a sweep: a session spec, its in-process flight, and the row of figures it yields.

A `RunSpec` is plain data (picklable, sent to a dask worker): the `--set` overrides of the grid
point, the seed and the duration. `run_one` flies it exactly as `sitl run --mode inprocess`
does — `load_config(config, overrides)` then `InProcessSession(cfg, out).run()`, the overrides
in the order `sitl run` builds them (`--set`…, then `--duration`, then `--seed`) — so
`RunSpec.command()` reproduces the row's figures bit for bit. It never raises: a session that
raises, or one that diverges (`divergence`), is a row with `crashed = True` and the error.
"""

from __future__ import annotations

import math
import os
import shlex
import socket
import time
import traceback
from dataclasses import dataclass
from typing import Any

from protocol.config import parse_override

# A hover has diverged (the row counts as crashed) when it tilts past this, ends this far
# from its setpoint, loses the target from the cameras' view for good (stereo), or any figure
# is not finite: well beyond any bound `sitl margin` uses — its stability criterion.
DIVERGED_TILT_DEG = 45.0
DIVERGED_ERROR_M = 0.5  # e.g. fallen from the 0.6 m setpoint to the ground

# The figures of a row, in CSV order (after run_id, the grid keys, seed and duration).
FIGURES = (
    "crashed", "error", "position_source",
    "rms_xy_m", "rms_z_m", "max_tilt_deg", "settle_time_s", "final_error_m",
    "vision_located_fraction", "vision_rms_error_m", "vision_p99_error_m", "target_lost",
    "attitude_error_max_deg",
    "lateral_loop_hz", "attitude_loop_hz", "position_fixes_used",
    "modem_latency_p50_ms", "modem_latency_p99_ms", "modem_up_lost",
    "e2e_latency_p50_ms", "e2e_latency_p99_ms", "failsafe_events",
    "vision_cpu_ms", "real_time_factor", "wall_time_s", "worker",
)
# Columns that depend on the host, not on the flight (left out of reproducibility checks).
HOST_DEPENDENT = ("vision_cpu_ms", "real_time_factor", "wall_time_s", "worker")


@dataclass(frozen=True)
class RunSpec:
    """What one run flies: grid point (key, override text), seed, duration, base config."""

    run_id: str
    params: tuple[tuple[str, str], ...]
    seed: int
    duration_s: float
    base_overrides: tuple[str, ...] = ()
    config_path: str | None = None
    out_dir: str | None = None  # None: nothing written (the sweep keeps only its CSV)

    def overrides(self) -> list[str]:
        """The `--set` list, in the order `sitl run` builds it."""
        return [*self.base_overrides, *(f"{k}={t}" for k, t in self.params),
                f"session.duration_s={float(self.duration_s)}", f"session.seed={self.seed}"]

    def param_values(self) -> dict[str, Any]:
        """The grid point's parsed values, by key (what the CSV shows)."""
        return {k: parse_override(f"{k}={t}")[1] for k, t in self.params}

    def command(self, out: str = "runs/rerun") -> str:
        """The `sitl run` command line that flies this run again."""
        argv = ["sitl", "run", "--mode", "inprocess", "--duration", str(float(self.duration_s)),
                "--seed", str(self.seed), "--out", out]
        if self.config_path:
            argv += ["--config", self.config_path]
        for o in [*self.base_overrides, *(f"{k}={t}" for k, t in self.params)]:
            argv += ["--set", o]
        return shlex.join(argv)


def _get(d: dict | None, *path: str) -> Any:
    for p in path:
        if not isinstance(d, dict):
            return None
        d = d.get(p)
    return d


def _link_figures(summary: dict, end_to_end: dict | None) -> dict[str, Any]:
    """The columns every kind's row shares: modem and end-to-end latency, uplink loss, the
    failsafe events."""
    return {
        "modem_latency_p50_ms": _get(summary, "latency_ms", "modem", "p50"),
        "modem_latency_p99_ms": _get(summary, "latency_ms", "modem", "p99"),
        "modem_up_lost": _get(summary, "links", "modem_up", "lost"),
        "e2e_latency_p50_ms": _get(end_to_end, "p50"),
        "e2e_latency_p99_ms": _get(end_to_end, "p99"),
        "failsafe_events": failsafe_events(summary.get("events") or []),
    }


def tracking_figures(summary: dict, end_to_end: dict | None = None) -> dict[str, Any]:
    """A row of a session that follows a target (seed 002's quadrotor), in the hover's
    columns: rms_xy_m / rms_z_m / final_error_m are the horizontal and vertical tracking
    errors (on truth, after convergence) and the last horizontal one; the loop rates are the
    on-board control loop's, the fixes used its camera updates."""
    tr = summary["tracking"]
    loop_hz = summary["rates_hz"]["control_loop"]
    return {
        "position_source": summary["position_source"],
        "rms_xy_m": tr["rms_horizontal_m"], "rms_z_m": tr["rms_vertical_m"],
        "max_tilt_deg": tr["max_tilt_deg"], "settle_time_s": None,
        "final_error_m": tr["final_horizontal_m"],
        "target_lost": summary["counters"]["target_not_in_view"] > 0,
        "lateral_loop_hz": loop_hz, "attitude_loop_hz": loop_hz,
        "position_fixes_used": summary["ekf"]["updates"]["pixels"],
        **_link_figures(summary, end_to_end),
        "real_time_factor": summary["real_time_factor"],
    }


def ozawa_figures(summary: dict, end_to_end: dict | None = None) -> dict[str, Any]:
    """A row of a seed-001 session (one of Table 2's cases) in the hover's columns: rms_xy_m /
    rms_z_m over the outcome's tail (its last third), settle_time_s the convergence time
    (1 cm, 0.5°), final_error_m |p − p*| at the end; the loop rates are the law's, the fixes
    used its frames; a flight that left its domain is `target_lost` and its reason an event."""
    o = summary["outcome"]
    nan = float("nan")
    law_hz = summary["rates_hz"]["ibvs_law"]
    return {
        "position_source": summary["position_source"],
        "rms_xy_m": o.get("rms_xy_tail_m", nan), "rms_z_m": o.get("rms_z_tail_m", nan),
        "max_tilt_deg": o.get("max_tilt_deg", nan), "settle_time_s": o.get("convergence_s"),
        "final_error_m": o.get("final_error_m", nan),
        "target_lost": summary["flight"]["ended"] != "completed",
        "lateral_loop_hz": law_hz, "attitude_loop_hz": law_hz,
        "position_fixes_used": summary["counters"]["frames_used"],
        **_link_figures(summary, end_to_end),
        "real_time_factor": summary["real_time_factor"],
    }


def summary_figures(summary: dict, end_to_end: dict | None = None) -> dict[str, Any]:
    """A row's flight figures from a session's summary (and its end-to-end latency dist)."""
    if "tracking" in summary:
        return tracking_figures(summary, end_to_end)
    if "outcome" in summary:
        return ozawa_figures(summary, end_to_end)
    h = summary["hover"]
    sp = summary["setpoint_m"]
    final = h["final_position_m"]
    vis = summary.get("vision")
    frames = _get(vis, "frames")
    located = _get(vis, "located")
    return {
        "position_source": summary["position_source"],
        "rms_xy_m": h["rms_xy_m"],
        "rms_z_m": h["rms_z_m"],
        "max_tilt_deg": h["max_tilt_deg"],
        "settle_time_s": h["settle_time_s"],
        "final_error_m": math.dist(final, sp),
        "vision_located_fraction": located / frames if frames else None,
        "vision_rms_error_m": _get(vis, "rms_error_m"),
        "vision_p99_error_m": _get(vis, "p99_error_m"),
        "target_lost": target_lost(summary.get("events") or []),
        "attitude_error_max_deg": _attitude_max(summary.get("attitude_error_deg")),
        "lateral_loop_hz": summary["rates_hz"]["lateral_loop"],
        "attitude_loop_hz": summary["rates_hz"]["attitude_loop"],
        "position_fixes_used": summary["counters"]["position_fixes_used"],
        **_link_figures(summary, end_to_end),
        "vision_cpu_ms": _get(vis, "processing_ms", "median"),
        "real_time_factor": summary["real_time_factor"],
    }


def target_lost(events: list[dict]) -> bool:
    """The fixes stopped and never came back: the last vision failsafe event is a loss
    (vision_stale / vision_lost) with no vision_recovered after it — the cameras lost the
    target for good (a stability criterion of `sitl margin`)."""
    last = None
    for e in events:
        if e.get("cause") in ("vision_stale", "vision_lost", "vision_recovered"):
            last = e["cause"]
    return last in ("vision_stale", "vision_lost")


def _attitude_max(block: dict | None) -> float | None:
    """The largest per-axis max of summary.json `attitude_error_deg`."""
    if not block:
        return None
    vals = [ax.get("max") for ax in block.values() if ax.get("max") is not None]
    return max(vals) if vals else None


def failsafe_events(events: list[dict]) -> str | None:
    """summary.json `events[]` in one cell: `cause→action@t_s` …, at most 6 (then +N)."""
    if not events:
        return None
    parts = [f"{e['cause']}→{e['action'].split(':')[0]}@{e['time_s']:.2f}" for e in events[:6]]
    return " ".join(parts) + (f" +{len(events) - 6}" if len(events) > 6 else "")


def divergence(fig: dict[str, Any]) -> str | None:
    """Why a flight counts as diverged, or None."""
    for k in ("rms_xy_m", "rms_z_m", "max_tilt_deg", "final_error_m"):
        v = fig.get(k)
        if v is None or not math.isfinite(v):
            return f"diverged: {k} is {v}"
    if fig["max_tilt_deg"] > DIVERGED_TILT_DEG:
        return f"diverged: max tilt {fig['max_tilt_deg']:.1f} deg > {DIVERGED_TILT_DEG:g}"
    if fig["final_error_m"] > DIVERGED_ERROR_M:
        why = (f"lost the hover: ends {fig['final_error_m']:.2f} m from the setpoint "
               f"(> {DIVERGED_ERROR_M:g} m)")
        return why + (f"; failsafe: {fig['failsafe_events']}" if fig.get("failsafe_events")
                      else "")
    if fig.get("target_lost") and fig.get("position_source") == "stereo":
        return ("diverged: the cameras lost the target for good"
                + (f"; failsafe: {fig['failsafe_events']}" if fig.get("failsafe_events")
                   else ""))
    return None


def base_row(spec: RunSpec) -> dict[str, Any]:
    """run_id, the grid point's values, seed and duration; every figure empty."""
    row: dict[str, Any] = {"run_id": spec.run_id, **spec.param_values(), "seed": spec.seed,
                           "duration_s": float(spec.duration_s)}
    row.update({k: None for k in FIGURES})
    row["crashed"] = False
    return row


def crashed_row(spec: RunSpec, error: str, wall_s: float | None = None) -> dict[str, Any]:
    """The row of a run that never produced figures (raised, or its worker died)."""
    row = base_row(spec)
    row.update({"crashed": True, "error": error, "wall_time_s": wall_s})
    return row


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Fly one run in this process; its row (never raises on a failing session)."""
    from tools.config import load_config
    from tools.session import InProcessSession

    wall0 = time.perf_counter()
    try:
        cfg = load_config(spec.config_path, spec.overrides())
        session = InProcessSession(cfg, spec.out_dir)
        summary = session.run()
        e2e = session.vehicle.timing_blocks({})["end_to_end_ms"]["total"]
        fig = summary_figures(summary, e2e)
    except Exception as e:  # a failing run is a row, never the end of a sweep
        last = traceback.extract_tb(e.__traceback__)[-1:]
        where = f" at {last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno}" if last else ""
        return crashed_row(spec, f"{type(e).__name__}: {e}{where}",
                           time.perf_counter() - wall0)
    row = base_row(spec)
    row.update(fig)
    reason = divergence(fig)
    row.update({"crashed": reason is not None, "error": reason,
                "wall_time_s": time.perf_counter() - wall0,
                "worker": f"{socket.gethostname()}:{os.getpid()}"})
    return row
