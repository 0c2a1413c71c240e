"""Real-time scheduling accuracy of a realtime paper-hover session, per topology.

    .venv/bin/python benchmarks/bench_timing.py [--topology vehicle_process|per_computer|both]
        [--duration 60] [--runs 3] [--set KEY=VALUE ...] [--repo PATH] [--baseline PATH]
        [--variant LABEL[@TOPOLOGY]:KEY=VALUE[,KEY=VALUE...] ...] [--keep DIR]

Each run is one `sitl run --mode realtime` session (seed 7, no GCS) of `--repo`'s code (this
checkout by default; `--baseline PATH` runs that checkout's vehicle-process sessions
interleaved with this one's, for a before/after on the same host in the same minutes).
`--variant` adds this checkout's sessions with more overrides, interleaved too (e.g.
`--variant normal:realtime.scheduler=normal` for the policy's effect alone; a label
`spin600@per_computer` runs the per-computer topology).
`vehicle_process` is today's topology (the plant, MCU1 and MCU2 in the vehicle process),
`per_computer` the four-process one (`session.topology = "per_computer"`; refused with exit
status 2 where the checkout has no such topology). Prints, per topology, the table of issue
18 — attitude loop, IMU, lateral loop: p50 / p99 / max release error (µs), rate error (ppm),
missed deadlines — each the median over the runs, with every task's row below it, the
real-time policy the processes got, and the machine and its load (1-minute load average
before and after each run; the host is shared, so compare figures of one run).
Targets (issue 18): attitude loop and IMU p99 ≤ 50 µs, lateral loop p99 ≤ 200 µs, rate error
≤ 20 ppm, 0 missed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.machine import describe  # noqa: E402

TOPOLOGIES = ("vehicle_process", "per_computer")
HEADLINE = ("attitude_loop", "imu", "lateral_loop")
TARGET_P99_US = {"attitude_loop": 50.0, "imu": 50.0, "lateral_loop": 200.0}


def topology_available(repo: Path, topology: str) -> str:
    """"" if `repo`'s configuration knows `session.topology = topology`, else why not."""
    if topology == "vehicle_process":
        return ""
    code = ("import sys; from tools.config import load_config; "
            f"load_config(None, ['session.topology={topology}'])")
    r = subprocess.run([sys.executable, "-c", code], cwd=repo, capture_output=True, text=True)
    if r.returncode == 0:
        return ""
    last = (r.stderr.strip().splitlines() or ["?"])[-1]
    return (f"the {topology} topology is not available in {repo} (loading "
            f"session.topology={topology}: {last}) — it comes with the per-computer topology "
            f"(issue 18 item 1); measure it once that is merged")


def run_session(repo: Path, topology: str, duration_s: float, overrides: list[str],
                out: Path) -> dict:
    """One realtime session of `repo`'s code into `out`; its timing.json."""
    sets = [f"session.duration_s={duration_s}", "session.seed=7", *overrides]
    if topology != "vehicle_process":
        sets.append(f"session.topology={topology}")
    cmd = [sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "realtime", "--out",
           str(out), "--gcs", "", "--no-status"]
    for s in sets:
        cmd += ["--set", s]
    r = subprocess.run(cmd, cwd=repo, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(repo)})
    if r.returncode != 0:
        raise RuntimeError(f"session failed (exit {r.returncode}): {r.stderr[-2000:]}")
    return json.loads((out / "timing.json").read_text())


def task_rows(timing: dict) -> dict[str, tuple]:
    """(p50, p99, max, rate error ppm, missed) of every task of one session."""
    out = {}
    for name, t in timing["tasks"].items():
        r = t["release_error_us"]
        periodic = t["kind"] == "periodic"  # a triggered task's rate is its trigger's
        out[name] = (r["p50"], r["p99"], r["max"], t["rate_error_ppm"] if periodic else None,
                     t["missed"] if periodic else None)
    return out


def policies(timing: dict) -> list[str]:
    """The real-time policy of each process that wrote a per_computer block."""
    seen = {}
    for comp, block in timing.get("per_computer", {}).items():
        p = block.get("process")
        if isinstance(p, dict) and "scheduler" not in p:  # {"role", "policy": {…}} blocks
            p = p.get("policy")
        if isinstance(p, dict) and "scheduler" in p:
            key = (p["role"], p["pid"])
            seen.setdefault(key, (p, []))[1].append(comp)
    lines = []
    for (role, _), (p, comps) in seen.items():
        what = f"SCHED_FIFO {p['priority']}" if p["scheduler"] == "fifo" else "normal"
        csw = p.get("context_switches") or {}
        gcp = p.get("gc_passes") or {}
        lines.append(f"{role} ({', '.join(comps)}): {what}, cpus {p.get('cpus') or 'any'}, gc"
                     f" {p.get('gc')}, spin {p.get('spin_us')} µs"
                     + (f", idle pollers on CPUs {p['idle_poll']}" if p.get("idle_poll") else "")
                     + "; involuntary context switches "
                     f"{csw.get('involuntary')}, GC passes {gcp.get('passes')} (max "
                     f"{gcp.get('max_us')} µs)"
                     + "".join(f"\n      WARNING {w}" for w in p.get("warnings", [])))
    return lines or ["(no per_computer block: a checkout before the real-time policy)"]


def _med(values: list) -> float | None:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def _fmt(v: float | None, spec: str) -> str:
    return format(v, spec) if v is not None else "—".rjust(int(spec.split(".")[0]))


def print_table(topology: str, runs: list[dict[str, tuple]], loads: list[tuple]) -> None:
    names = list(HEADLINE) + [n for n in runs[0] if n not in HEADLINE]
    print(f"\n== {topology}: median of {len(runs)} run(s); load before→after each "
          f"run: {', '.join(f'{a:.2f}→{b:.2f}' for a, b in loads)}")
    print(f"{'task':16} {'p50 µs':>8} {'p99 µs':>8} {'max µs':>9} {'rate err ppm':>13} "
          f"{'missed':>7}  target p99")
    for name in names:
        rows = [r[name] for r in runs if name in r]
        if not rows:
            continue
        med = [_med(list(col)) for col in zip(*rows, strict=True)]
        target = TARGET_P99_US.get(name)
        verdict = "" if target is None or med[1] is None else \
            f"  ≤ {target:.0f}: {'met' if med[1] <= target else 'MISSED'}"
        print(f"{name:16} {_fmt(med[0], '8.0f')} {_fmt(med[1], '8.0f')} "
              f"{_fmt(med[2], '9.0f')} {_fmt(med[3], '13.1f')} {_fmt(med[4], '7.0f')}"
              f"{verdict}")
        if name == HEADLINE[-1]:
            print("-" * 70)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--topology", choices=[*TOPOLOGIES, "both"], default="both")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    help="a config override for every session (e.g. realtime.scheduler=normal)")
    ap.add_argument("--repo", type=Path, default=ROOT,
                    help="the checkout whose code runs the sessions (default: this one)")
    ap.add_argument("--baseline", type=Path,
                    help="also run this checkout's vehicle-process sessions, interleaved")
    ap.add_argument("--variant", action="append", default=[],
                    help="LABEL[@TOPOLOGY]:KEY=VALUE[,KEY=VALUE…]: also sessions of this "
                         "checkout with these overrides (vehicle_process unless @per_computer),"
                         " interleaved")
    ap.add_argument("--keep", type=Path, help="keep each session directory under DIR")
    args = ap.parse_args()
    if args.duration <= 0 or args.runs < 1:
        print("bench_timing: --duration must be > 0 and --runs ≥ 1", file=sys.stderr)
        return 2
    topologies = list(TOPOLOGIES) if args.topology == "both" else [args.topology]
    for topo in topologies:
        why = topology_available(args.repo, topo)
        if why:
            print(f"bench_timing: {why}", file=sys.stderr)
            return 2
    # (label, checkout, topology), interleaved run by run: all see the same host.
    variants = [(t, args.repo, t, []) for t in topologies]
    if args.baseline is not None:
        variants.insert(0, ("baseline vehicle_process", args.baseline, "vehicle_process", []))
    for v in args.variant:
        label, sep, sets = v.partition(":")
        name, _, topo = label.partition("@")
        topo = topo or "vehicle_process"
        if not sep or not name or "=" not in sets or topo not in TOPOLOGIES:
            print(f"bench_timing: --variant must be LABEL[@TOPOLOGY]:KEY=VALUE[,…] (TOPOLOGY "
                  f"one of {', '.join(TOPOLOGIES)}), not {v!r}", file=sys.stderr)
            return 2
        why = topology_available(args.repo, topo)
        if why:
            print(f"bench_timing: {why}", file=sys.stderr)
            return 2
        variants.append((label, args.repo, topo, sets.split(",")))
    print(f"machine: {describe()}")
    print(f"code: {args.repo}{f' (baseline {args.baseline})' if args.baseline else ''}; sets: "
          f"{args.overrides or 'none'}; {args.runs} × {args.duration:g} s realtime each")
    results: dict[str, tuple[list, list, list]] = {v[0]: ([], [], []) for v in variants}
    for i in range(args.runs):
        for label, repo, topo, extra in variants:
            runs, loads, pols = results[label]
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            with tempfile.TemporaryDirectory() as d:
                tag = label.replace(" ", "_")
                out = (args.keep / f"{tag}_{i + 1}") if args.keep else Path(d)
                sets = [] if repo == args.baseline else args.overrides  # a checkout before
                timing = run_session(repo, topo, args.duration, sets + extra, out)  # [realtime]
            runs.append(task_rows(timing))
            loads.append((load0, os.getloadavg()[0]))
            pols.append(policies(timing))
            print(f"  {label} run {i + 1}: {time.perf_counter() - t0:.0f} s wall, "
                  f"attitude p99 {runs[-1].get('attitude_loop', (0, 0))[1]:.0f} µs, load "
                  f"{loads[-1][0]:.2f}→{loads[-1][1]:.2f}", flush=True)
    for label, *_ in variants:
        runs, loads, pols = results[label]
        print_table(label, runs, loads)
        print("processes (last run): " + "\n  ".join(["", *pols[-1]]))
    print(f"\nmachine: {describe()}  (1-minute load after the runs; the idle pollers, while "
          "they run, count in it: one per CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
