"""`timing.json`: how closely a session kept each rate and what each delay was.

Built only from the scheduler's release records and the links' delivery records (never from
ad-hoc timing prints). Schema (all times µs unless the key says ms; see docs/timing.md):

    schema, mode, clock ("sim" | "wall"), sim_time_s
    tasks.<name>: kind (periodic | triggered), computer, nominal_period_us, releases,
        achieved_rate_hz, rate_error_ppm, release_error_us{mean, p50, p99, max},
        execution_us{mean, p99, max} (host CPU time of the callable), budget_us, overruns
        (over budget), missed (released a period late)
    links.<name>: messages, bytes, delivered, lost, duplicates, latency_ms{mean, p50, p99, max}
    end_to_end_ms: exposure → PWM write on M5–M8 for each fix used, total and per stage
        {capture_usb, vision_processing, modem, wait_for_lateral_loop, loop_execution},
        each {n, mean, p50, p99, max}
    computers.<mcu1|mcu2>: configured_offset_us, configured_drift_ppm, measured_drift_ppm
        (rate error of a task released on that computer's clock, against session time)
    topology ("vehicle_process" | "per_computer")
    per_computer.<computer>: process (the real-time policy the hosting process got, its
        context switches and GC passes; None on SimClock), clock {offset_us, drift_ppm},
        tasks.<name>{kind, releases, rate_error_ppm, release_error_us{p50, p99, max},
        missed, overruns} measured on that computer's own clock view — one block per
        computer, written by the process that runs it and merged by `merge_timing`
"""

from __future__ import annotations

from typing import Any

import numpy as np

from firmware_sim.vehicle_config import VehicleConfig
from protocol.scheduler import ReleaseRecords, Scheduler
from protocol.stats import IntHistogram, decode_log_bins, dist_from_hist, encode_log_bins

SCHEMA = 1

# Which computer's clock each task runs on, for the report.
COMPUTER = {"physics": "simulator", "imu": "imu", "attitude_loop": "mcu1",
            "camera": "cameras", "position_source": "ideal_sensor", "lateral_loop": "mcu2",
            "telemetry": "mcu2", "vision": "ground_pc"}


def dist(values: np.ndarray | list[float]) -> dict[str, float | int | None]:
    """n, mean, p50, p99, max of a sample (None when empty)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"n": 0, "mean": None, "p50": None, "p99": None, "max": None}
    return {"n": int(a.size), "mean": float(a.mean()), "p50": float(np.percentile(a, 50)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def mean_rate_hz(start_us: np.ndarray) -> float:
    """Mean release rate: 1 / the least-squares slope of start time against release index.

    Robust to one late first or last release (which would bias (n − 1)/(last − first) by
    its lateness over the span); exact on SimClock, where every start is on its deadline.
    """
    n = len(start_us)
    if n < 2:
        return 0.0
    k = np.arange(n, dtype=float)
    t = start_us.astype(float) - float(start_us[0])
    kc = k - k.mean()
    slope = float(np.dot(kc, t - t.mean()) / np.dot(kc, kc))
    return 1e6 / slope if slope > 0 else 0.0


def records_rate_hz(rec: ReleaseRecords) -> float:
    """`mean_rate_hz` over every release of a task, folded (exact sums) or raw."""
    start = np.frombuffer(rec.start, dtype=np.int64)
    if rec.folded is None:
        return mean_rate_hz(start)
    slope = rec.folded.starts.merged(start).slope()
    return 1e6 / slope if slope else 0.0


def release_error_histogram(rec: ReleaseRecords) -> IntHistogram:
    """Exact histogram of |start − planned| over every release."""
    h = rec.folded.error_us.copy() if rec.folded is not None else IntHistogram()
    h.add(np.abs(np.frombuffer(rec.start, dtype=np.int64)
                 - np.frombuffer(rec.planned, dtype=np.int64)))
    return h


def release_figures(rec: ReleaseRecords) -> tuple[int, float, dict, dict]:
    """(releases, achieved rate Hz, release error µs dist, execution µs dist) of one task.

    From the raw arrays exactly as ever while nothing is folded; for a long session from the
    folded statistics plus the raw tail (release error exact, execution time to
    0.1 % (log-spaced bins), its mean and max exact).
    """
    planned = np.frombuffer(rec.planned, dtype=np.int64)
    start = np.frombuffer(rec.start, dtype=np.int64)
    cpu_ns = np.frombuffer(rec.cpu_ns, dtype=np.int64)
    if rec.folded is None:
        return (len(start), mean_rate_hz(start), dist(np.abs(start - planned)),
                dist(cpu_ns / 1000.0))
    f = rec.folded
    n = len(rec)
    bins = f.cpu_bins.copy()
    bins.add(encode_log_bins(cpu_ns))
    cpu = {"n": n, "mean": (f.cpu_ns_total + int(cpu_ns.sum())) / n / 1000.0,
           "p50": float(bins.percentile(50, decode_log_bins)) / 1000.0,  # type: ignore
           "p99": float(bins.percentile(99, decode_log_bins)) / 1000.0,  # type: ignore
           "max": max(f.cpu_ns_max, int(cpu_ns.max()) if cpu_ns.size else 0) / 1000.0}
    return n, records_rate_hz(rec), dist_from_hist(release_error_histogram(rec)), cpu


def task_timing(sched: Scheduler, nominal_triggered_us: int) -> dict[str, Any]:
    """Per-task figures from the release records."""
    out: dict[str, Any] = {}
    for name, task in sched.tasks.items():
        rec = task.records
        if rec is None:
            continue
        periodic = task.period_us is not None
        nominal = task.period_us if periodic else nominal_triggered_us
        n, rate, e, cpu = release_figures(rec)
        # On a wall clock the physics step runs on demand (Scheduler._run_until_wall): every
        # step, none skipped, just before the event that observes it — so its rate in
        # session time is the nominal one by construction, and its "release error" is the
        # world model's catch-up lag behind the wall clock.
        on_demand = periodic and task.batch and not sched.simulated
        if on_demand and n > 1:
            rate = 1e6 / task.period_us
        out[name] = {
            "kind": "on_demand" if on_demand else "periodic" if periodic else "triggered",
            "computer": task.computer or COMPUTER.get(name, "?"),
            "nominal_period_us": nominal,
            "releases": n,
            "achieved_rate_hz": rate,
            "rate_error_ppm": (rate * nominal / 1e6 - 1.0) * 1e6 if rate and nominal else None,
            "release_error_us": {k: e[k] for k in ("mean", "p50", "p99", "max")},
            "execution_us": {k: cpu[k] for k in ("mean", "p99", "max")},
            "budget_us": task.budget_us,
            "overruns": task.overruns,
            "missed": task.missed,
        }
    return out


def link_timing(links: dict[str, Any]) -> dict[str, Any]:
    """Per-link figures from the delivery records."""
    out = {}
    for name, lk in links.items():
        d = dist_from_hist(lk.latency_histogram(), 1e-3) if lk.folded_latency_us is not None \
            else dist(lk.latencies_us() / 1000.0)
        out[name] = {"messages": lk.stats.sent, "bytes": lk.stats.bytes,
                     "delivered": lk.stats.delivered, "lost": lk.stats.lost,
                     "duplicates": lk.stats.duplicated,
                     "latency_ms": {k: d[k] for k in ("mean", "p50", "p99", "max")}}
    return out


def end_to_end_timing(paths: list[tuple[int, int, int, int, int, int]]) -> dict[str, Any]:
    """Exposure → PWM change on M5–M8, decomposed per stage (ms).

    `paths` may be a `protocol.stats.FoldingRows` (the vehicle's bounded log) whose oldest
    rows were folded into per-stage histograms: then the figures come from those.
    """
    if getattr(paths, "folded", None) is not None:
        hs = paths.histograms()  # type: ignore[attr-defined]
        return {"total": dist_from_hist(hs[5], 1e-3),
                "stages": {name: dist_from_hist(h, 1e-3)
                           for name, h in zip(STAGES, hs[:5], strict=True)}}
    if not paths:
        return {"total": dist([]), "stages": {}}
    a = np.asarray(paths, dtype=np.int64)
    exp, arrival, sent, delivered, start, end = (a[:, i] for i in range(6))
    ms = 1e-3
    return {
        "total": dist((end - exp) * ms),
        "stages": {
            "capture_usb": dist((arrival - exp) * ms),
            "vision_processing": dist((sent - arrival) * ms),
            "modem": dist((delivered - sent) * ms),
            "wait_for_lateral_loop": dist((start - delivered) * ms),
            "loop_execution": dist((end - start) * ms),
        },
    }


def release_samples(sched: Scheduler) -> dict[str, np.ndarray]:
    """Every recorded task's release errors (`release_error_us/<task>`) and the raw window's
    timeline (`releases_us/<task>`: planned, start, end; session µs): what ran when — e.g.
    which task was still running when a late release was due."""
    out: dict[str, np.ndarray] = {}
    for name, task in sched.tasks.items():
        rec = task.records
        if rec is not None and len(rec):
            out[f"release_error_us/{name}"] = np.abs(
                np.frombuffer(rec.start, dtype=np.int64) - np.frombuffer(rec.planned,
                                                                         dtype=np.int64)) \
                if rec.folded is None else release_error_histogram(rec).samples()
            out[f"releases_us/{name}"] = np.stack(
                [np.frombuffer(a, dtype=np.int64) for a in (rec.planned, rec.start, rec.end)],
                axis=1)
    return out


def process_samples(parts: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One timing_samples.npz from each process's arrays (role → `release_samples` plus
    the real-time policy's `samples`) of the per-computer topology: each task's arrays under
    their usual names (a task name two processes share kept as `<task>@<role>` for each, as
    `merge_timing` does), each process's deliveries, late coarse waits and GC passes as
    `<name>@<role>`, and `tasks@<role>` naming its tasks — so that
    `benchmarks/timing_timeline.py` looks for what held a release up in its own process."""
    seen: dict[str, int] = {}
    for arrays in parts.values():
        for key in arrays:
            seen[key] = seen.get(key, 0) + 1
    out: dict[str, np.ndarray] = {}
    for role, arrays in parts.items():
        tasks = []
        for key, a in arrays.items():
            kind, _, task = key.partition("/")
            if not task:
                out[f"{key}@{role}"] = a
                continue
            if seen[key] > 1:
                task = f"{task}@{role}"
            out[f"{kind}/{task}"] = a
            if kind == "releases_us":
                tasks.append(task)
        out[f"tasks@{role}"] = np.array(sorted(tasks), dtype=str)
    return out


def timing_samples(vehicle: Any, sched: Scheduler) -> dict[str, np.ndarray]:
    """The raw samples behind timing.json (for histograms): release errors, latencies, stages."""
    out = release_samples(sched)
    for name, lk in vehicle.links.items():
        out[f"latency_us/{name}"] = lk.latencies_us()
    out.update(vehicle.timing_arrays())
    return out


STAGES = ("capture_usb", "vision_processing", "modem", "wait_for_lateral_loop",
          "loop_execution")


def octorotor_timing_arrays(vehicle: Any) -> dict[str, np.ndarray]:
    """The octorotor's end-to-end samples: exposure → PWM on M5–M8, per stage."""
    out: dict[str, np.ndarray] = {}
    if vehicle.probe.end_to_end:
        a = np.asarray(vehicle.probe.end_to_end, dtype=np.int64)
        out["end_to_end_us/stages"] = np.diff(a, axis=1)  # 5 stage columns, see STAGES
        out["end_to_end_us/total"] = a[:, 5] - a[:, 0]
    return out


def octorotor_timing_blocks(vehicle: Any, tasks: dict[str, Any]) -> dict[str, Any]:
    """timing.json's `end_to_end_ms` and `computers` of the octorotor (MCU1, MCU2)."""
    computers = {}
    for name, view, task in (("mcu1", vehicle.mcu1_clock, "attitude_loop"),
                             ("mcu2", vehicle.mcu2_clock, "telemetry")):
        t = tasks.get(task, {})
        computers[name] = {"configured_offset_us": view.offset_us,
                           "configured_drift_ppm": view.drift_ppm,
                           "measured_drift_ppm": t.get("rate_error_ppm"),
                           "measured_from": task}
    return {"end_to_end_ms": end_to_end_timing(vehicle.probe.end_to_end),
            "computers": computers}


def build_timing(mode: str, cfg: VehicleConfig, vehicle: Any,
                 sched: Scheduler, process: dict[str, Any] | None = None,
                 topology: str | None = None) -> dict[str, Any]:
    """The whole timing.json for a session (vehicle side: it owns the clock); the vehicle
    adds its end-to-end path and its computers' clocks (`timing_blocks`). `process`: the
    real-time policy this process got (`TimedProcess.process_block`), for `per_computer`;
    `topology`: by default `session.topology` where the configuration has it."""
    if topology is None:
        topology = getattr(cfg.session, "topology", "vehicle_process")
    tasks = task_timing(sched, vehicle.triggered_period_us())
    return {
        "schema": SCHEMA,
        "mode": mode,
        "clock": "sim" if getattr(sched.clock, "is_simulated", False) else "wall",
        "sim_time_s": vehicle.plant.t_us / 1e6,  # the plant's time: the session flown
        "tasks": tasks,
        "links": link_timing(vehicle.links),
        **vehicle.timing_blocks(tasks),
        "topology": topology,
        "per_computer": per_computer_timing(sched, tasks, process),
    }


def own_clock_figures(task: dict[str, Any], drift_ppm: float) -> dict[str, Any]:
    """One task's figures on its computer's own clock: local = offset + session·(1 + d).

    A task released every P of local time comes every P / (1 + d) of session time, so its
    rate error on its own clock is (1 + e_session) / (1 + d) − 1 (≈ 0 for a drifting MCU
    that keeps its rate); release errors scale by (1 + d) (µs of local time)."""
    d = drift_ppm * 1e-6
    e = task["rate_error_ppm"]
    err = task["release_error_us"]
    return {"kind": task["kind"], "releases": task["releases"],
            "rate_error_ppm": None if e is None else ((1 + e * 1e-6) / (1 + d) - 1) * 1e6,
            "release_error_us": {k: None if err[k] is None else err[k] * (1 + d)
                                 for k in ("p50", "p99", "max")},
            "missed": task["missed"], "overruns": task["overruns"]}


def per_computer_timing(sched: Scheduler, tasks: dict[str, Any],
                        process: dict[str, Any] | None) -> dict[str, Any]:
    """timing.json's `per_computer`: one block per computer this process runs (its tasks on
    its own clock view, the policy of the process hosting it)."""
    out: dict[str, Any] = {}
    for name, fig in tasks.items():
        view = sched.tasks[name].view
        block = out.setdefault(fig["computer"], {
            "process": process,
            "clock": {"offset_us": view.offset_us, "drift_ppm": view.drift_ppm},
            "tasks": {}})
        block["tasks"][name] = own_clock_figures(fig, block["clock"]["drift_ppm"])
    return out


def _process_role(part: dict[str, Any]) -> str | None:
    """The role of the process that wrote a timing part (its `process` block), if it says."""
    proc = part.get("process")
    return proc.get("role") if isinstance(proc, dict) else None


class TimingMergeError(ValueError):
    """Per-process timing dicts that cannot be one session's (names what disagrees)."""


def merge_timing(parts: list[dict[str, Any]], topology: str = "per_computer") -> dict[str, Any]:
    """One session's timing.json from the timing dicts its processes wrote (per-computer
    topology: plant, MCU1, MCU2, … each write theirs on their own clock).

    `per_computer`: every computer's block from the one process that ran it (a computer in
    two parts is an error). `tasks`, `links`, `computers`: the union; a name two processes
    both report (e.g. each one's `log_flush`) is kept as `name@computer` for each. `schema`,
    `mode`, `clock` must agree; `sim_time_s` is the largest; any other block (end-to-end
    path, modem queues) comes from the first part that has it."""
    if not parts:
        raise TimingMergeError("no timing to merge")
    out: dict[str, Any] = {}
    for key in ("schema", "mode", "clock"):
        values = {p.get(key) for p in parts}
        if len(values) > 1:
            raise TimingMergeError(f"the processes disagree on '{key}': {sorted(map(str, values))}")
        out[key] = parts[0].get(key)
    out["sim_time_s"] = max(p.get("sim_time_s") or 0.0 for p in parts)
    out["topology"] = topology
    per: dict[str, Any] = {}
    owner: dict[str, int] = {}
    for i, p in enumerate(parts):
        for comp, block in p.get("per_computer", {}).items():
            if comp in per:
                raise TimingMergeError(f"computer '{comp}' is reported by processes "
                                       f"{owner[comp]} and {i}")
            per[comp], owner[comp] = block, i
    for key in ("tasks", "links"):
        seen: dict[str, list[tuple[int, Any]]] = {}
        for i, p in enumerate(parts):
            for name, v in p.get(key, {}).items():
                seen.setdefault(name, []).append((i, v))
        merged: dict[str, Any] = {}
        for name, entries in seen.items():
            if len(entries) == 1:
                merged[name] = entries[0][1]
                continue
            for i, v in entries:
                where = (v.get("computer") if isinstance(v, dict) else None) \
                    or _process_role(parts[i]) or f"process{i}"
                merged[f"{name}@{where}"] = v
        out[key] = merged
    out["computers"] = {k: v for p in parts for k, v in p.get("computers", {}).items()}
    for p in parts:
        for k, v in p.items():
            if k != "process":  # one process's own block: kept in its per_computer blocks
                out.setdefault(k, v)
    out["per_computer"] = per
    return out
