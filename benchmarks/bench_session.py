"""Session speed: stereo and ideal-sensor hovers, in-process and lockstep, and the start-up.

    .venv/bin/python benchmarks/bench_session.py [--runs 5] [--duration 30]
        [--baseline CHECKOUT] [--no-lockstep] [--no-startup] [--no-components]

Each figure is the median of `--runs` runs (5), each run in a fresh process, with the
machine's load printed beside it:

- **in-process ideal-sensor hover** (`session.position_source = "ideal"`: truth + noise every
  55 ms, fixed latency) and **in-process stereo hover** (the default configuration: cameras,
  rendering, the ground station's vision), seed 7, `--duration` s at 1 kHz physics: the
  real-time factor on wall time (as `summary.json` reports it) and on the process's CPU time
  of the flight (on a shared host the wall figure carries the host's contention, the CPU
  figure much less);
- **lockstep** stereo (vehicle and ground station as two processes, `tools.two_process`):
  the wall real-time factor of `summary.json`, and the CPU figure of both processes together
  *including* their start-up (their rusage). (A lockstep session with the ideal sensor does
  not run: its station exits when no frames travel the video link.)
- **start-up**: `sitl run --duration 1` from the launch to the plant's first physics step
  and to its exit (`benchmarks/bench_startup.py`'s measurement).

`--baseline CHECKOUT` measures the same in another checkout (e.g. a worktree of the previous
commit) with this interpreter's packages, run for run interleaved with this one, so both
see the same host: the figures side by side. Then (not with the baseline) the cost of the
pieces, each replayed alone on the inputs it saw in a recorded ideal-sensor hover: the plant
step, the IMU sample, MCU1's attitude filter update and mixer, MCU2's position filter
(update + extrapolation) and one CAN frame through the python-can wire.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from firmware_sim import can_frames  # noqa: E402
from firmware_sim.mcu1.attitude_estimator import AttitudeEstimator  # noqa: E402
from firmware_sim.mcu1.mixer import MainRotorMixer  # noqa: E402
from firmware_sim.mcu2.position_estimator import LatencyAwarePositionFilter  # noqa: E402
from firmware_sim.vehicle.dynamics import Aircraft  # noqa: E402
from firmware_sim.vehicle.imu import Imu  # noqa: E402
from firmware_sim.vehicle.rotors import motor_maps  # noqa: E402
from protocol.clock import SimClock  # noqa: E402
from protocol.link import Link  # noqa: E402
from protocol.scheduler import Scheduler  # noqa: E402
from protocol.wire import CanWire  # noqa: E402
from tools.config import load_config  # noqa: E402
from tools.session import InProcessSession  # noqa: E402

# The benchmarked scenario: the paper hover with the IDEAL POSITION SENSOR.
IDEAL_SENSOR = 'session.position_source="ideal"'


def hover_config(duration_s: float) -> Any:
    return load_config(overrides=[f"session.duration_s={duration_s}", "session.seed=7",
                                  IDEAL_SENSOR])


def _vehicle(session: InProcessSession) -> Any:
    """The object holding plant, IMU and MCUs (the session itself in older layouts)."""
    return getattr(session, "vehicle", session)


def physics_step_us(n: int = 50_000) -> float:
    """µs of process CPU time per plant step (hover start)."""
    cfg = load_config()
    a = Aircraft(cfg.vehicle, cfg.rotors, 1000)
    a.reset(0, (0.0, 1.4, 0.6))
    step = a.step
    t0 = time.process_time()
    for _ in range(n):
        step()
    return (time.process_time() - t0) / n * 1e6


# -- components, replayed on recorded inputs ---------------------------------------------
def _record(duration_s: float) -> tuple[Any, dict[str, list]]:
    """Fly a short ideal-sensor hover, keeping the inputs of each component."""
    cfg = hover_config(duration_s)
    s = InProcessSession(cfg, None)
    v = _vehicle(s)
    rec: dict[str, list] = {"imu": [], "att": [], "mix": [], "pos": [], "can": []}

    def spy(obj: Any, name: str, keep: Callable[..., None]) -> None:
        f = getattr(obj, name)

        def wrapped(*args: Any) -> Any:
            keep(*args)
            return f(*args)
        setattr(obj, name, wrapped)

    spy(v.imu.imu, "sample", lambda t, r, sf, R: rec["imu"].append((t, list(r), list(sf), R)))
    spy(v.mcu1.estimator, "update", lambda smp: rec["att"].append(smp))
    spy(v.mcu1.mixer, "thrusts", lambda *a: rec["mix"].append(a))
    flt = v.mcu2.filter
    spy(flt, "update", lambda *a: rec["pos"].append(("update", a)))
    spy(flt, "estimate_at", lambda *a: rec["pos"].append(("estimate_at", a)))
    for mcu in (v.mcu1, v.mcu2):  # the MCUs hold their wire's `send` as `send_can`
        spy(mcu, "send_can", lambda t, msg: rec["can"].append(msg))
    s.run()
    return cfg, rec


def _best_us(make: Callable[[], Any], run: Callable[[Any], None], calls: int,
             reps: int = 5) -> float:
    best = float("inf")
    for _ in range(reps):
        obj = make()
        t0 = time.process_time()
        run(obj)
        best = min(best, time.process_time() - t0)
    return best / max(calls, 1) * 1e6


def component_costs(duration_s: float = 10.0) -> dict[str, tuple[float, int]]:
    """µs of process CPU time per call of each component (best of 5 replays) and the calls
    per 30 s of flight."""
    cfg, rec = _record(duration_s)
    per30 = 30.0 / duration_s
    out: dict[str, tuple[float, int]] = {}
    out["plant step"] = (physics_step_us(20_000), 30_000)
    out["IMU sample"] = (_best_us(
        lambda: Imu(cfg.imu, np.random.default_rng(1)),
        lambda imu: [imu.sample(*x) for x in rec["imu"]], len(rec["imu"])),
        round(len(rec["imu"]) * per30))
    field = cfg.imu.earth_field_gauss
    out["MCU1 attitude filter update"] = (_best_us(
        lambda: AttitudeEstimator(cfg.mcu1.estimator, cfg.vehicle.gravity_m_s2,
                                  math.atan2(field[1], field[0])),
        lambda e: [e.update(smp) for smp in rec["att"]], len(rec["att"])),
        round(len(rec["att"]) * per30))
    a = Aircraft(cfg.vehicle, cfg.rotors, 1000)
    maps = motor_maps(cfg.rotors)
    out["MCU1 mixer (thrusts + PWM)"] = (_best_us(
        lambda: MainRotorMixer(a.W, maps),
        lambda m: [m.pwm(m.thrusts(*x)) for x in rec["mix"]], len(rec["mix"])),
        round(len(rec["mix"]) * per30))
    n_upd = sum(1 for kind, _ in rec["pos"] if kind == "update")

    def replay_pos(f: LatencyAwarePositionFilter) -> None:
        for kind, args in rec["pos"]:
            getattr(f, kind)(*args)
    out["MCU2 position filter (update + estimate)"] = (_best_us(
        lambda: LatencyAwarePositionFilter(cfg.mcu2.accel_noise_m_s2,
                                           cfg.mcu2.measurement_noise_m),
        replay_pos, n_upd), round(n_upd * per30))

    def can_wire() -> tuple[Scheduler, CanWire]:
        sched = Scheduler(SimClock())
        return sched, CanWire(Link("bench_can", cfg.can), sched, lambda t, m: None)

    def replay_can(pair: tuple[Scheduler, CanWire]) -> None:
        sched, wire = pair
        for i, msg in enumerate(rec["can"]):
            wire.send(i * 1000, msg)
        sched.run_until(len(rec["can"]) * 1000 + 1_000_000)
        wire.close()
    msgs = rec["can"] or [can_frames.lateral_frame(0.0, 0.0)]
    out["CAN frame (send + python-can in-process bus + receive)"] = (_best_us(
        can_wire, replay_can, len(msgs)), round(len(rec["can"]) * per30))
    return out


def _steal_share(seconds: float = 1.0) -> float | None:
    """Share of CPU time the hypervisor took from this VM over `seconds` (Linux)."""
    def read() -> list[int] | None:
        try:
            with open("/proc/stat", encoding="ascii") as f:
                return [int(x) for x in f.readline().split()[1:]]
        except (OSError, ValueError):
            return None
    a = read()
    time.sleep(seconds)
    b = read()
    if not a or not b or len(a) < 8:
        return None
    d = [y - x for x, y in zip(a, b, strict=True)]
    return d[7] / sum(d) if sum(d) else None


# -- sessions, each in a fresh process -----------------------------------------------------
_INPROCESS = """
import json, os, sys, time
from tools.config import load_config
from tools.session import InProcessSession
s = InProcessSession(load_config(overrides=json.loads(sys.argv[1])), None)
c0 = time.process_time()
summary = s.run()
cpu = time.process_time() - c0
print(json.dumps({"rtf": summary["real_time_factor"], "cpu_rtf": summary["sim_time_s"] / cpu,
                  "source": summary["position_source"], "load": os.getloadavg()[0]}))
"""

_LOCKSTEP = """
import json, os, resource, sys, tempfile, time
from pathlib import Path
from tools.two_process import run_two_process
c0 = time.process_time()
with tempfile.TemporaryDirectory() as d:
    summary = run_two_process("lockstep", Path(d), None, json.loads(sys.argv[1]), gcs="")
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = time.process_time() - c0 + ru.ru_utime + ru.ru_stime
print(json.dumps({"rtf": summary["real_time_factor"], "cpu_rtf": summary["sim_time_s"] / cpu,
                  "source": summary.get("position_source"), "load": os.getloadavg()[0]}))
"""


def _env(root: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "PYTHONPATH": str(root)}


def session_run(root: Path, mode: str, kind: str, duration_s: float) -> dict[str, Any]:
    """One session of `kind` ("ideal" | "stereo") in `mode` ("inprocess" | "lockstep") of
    the checkout `root`, in a fresh process: {rtf, cpu_rtf, source, load}."""
    overrides = [f"session.duration_s={duration_s}", "session.seed=7"]
    if kind == "ideal":
        overrides.append(IDEAL_SENSOR)
    code = _INPROCESS if mode == "inprocess" else _LOCKSTEP
    p = subprocess.run([sys.executable, "-c", code, json.dumps(overrides)], cwd=root,
                       capture_output=True, text=True, env=_env(root), timeout=900)
    if p.returncode != 0:
        raise RuntimeError(f"{mode} {kind} session in {root} failed: {p.stderr[-800:]}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert (out["source"] == "ideal") == (kind == "ideal"), out
    return out


def _median_line(label: str, runs: list[dict[str, Any]]) -> str:
    rtf = [r["rtf"] for r in runs]
    cpu = [r["cpu_rtf"] for r in runs]
    load = [r["load"] for r in runs]
    return (f"{label}: {statistics.median(rtf):5.1f}x wall (runs {min(rtf):.1f}-{max(rtf):.1f}), "
            f"{statistics.median(cpu):5.1f}x CPU (runs {min(cpu):.1f}-{max(cpu):.1f}); "
            f"load {min(load):.2f}-{max(load):.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per figure (median)")
    ap.add_argument("--duration", type=float, default=30.0, help="session time per run, s")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another checkout measured side by side (e.g. the previous commit)")
    ap.add_argument("--no-lockstep", action="store_true", help="skip the lockstep sessions")
    ap.add_argument("--no-startup", action="store_true", help="skip the start-up runs")
    ap.add_argument("--no-components", action="store_true",
                    help="skip the per-component replays")
    args = ap.parse_args()
    from benchmarks.bench_startup import inprocess_run

    here = Path(__file__).resolve().parent.parent
    roots = {"this": here}
    if args.baseline is not None:
        if not (args.baseline / "tools" / "session.py").is_file():
            print(f"--baseline: {args.baseline} is not a checkout of this project",
                  file=sys.stderr)
            return 2
        roots = {"baseline": args.baseline.resolve(), "this": here}
    steal = _steal_share()
    print(f"machine: {describe()}"
          + (f", hypervisor steal {steal * 100:.0f}%" if steal is not None else ""))
    print(f"scenario: paper hover, seed 7, {args.duration:.0f} s at 1 kHz physics; ideal = "
          f"{IDEAL_SENSOR}, stereo = the default configuration; {args.runs} runs per figure, "
          + ", ".join(f"{k} = {v}" for k, v in roots.items()))
    cases = [("inprocess", "ideal"), ("inprocess", "stereo")]
    if not args.no_lockstep:
        # Lockstep with the ideal sensor does not run (at 4a1dda2: the station process exits
        # with "video link lost before the vehicle's END" when no frames travel): stereo only.
        cases.append(("lockstep", "stereo"))
    results: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as d:  # each checkout's bytecode compiled once
        for name, root in roots.items():
            inprocess_run(Path(d) / f"warm-{name}", root)
    for mode, kind in cases:
        for i in range(args.runs):
            for name, root in roots.items():  # interleaved: both see the same host
                r = session_run(root, mode, kind, args.duration)
                results.setdefault((mode, kind, name), []).append(r)
                print(f"  {mode} {kind} run {i + 1} ({name}): {r['rtf']:.1f}x wall, "
                      f"{r['cpu_rtf']:.1f}x CPU, load {r['load']:.2f}", flush=True)
    startup: dict[str, list[tuple[float, float, float]]] = {}
    if not args.no_startup:
        for i in range(args.runs):
            for name, root in roots.items():
                with tempfile.TemporaryDirectory() as d:
                    first, end = inprocess_run(Path(d) / "s", root)
                startup.setdefault(name, []).append((first, end, os.getloadavg()[0]))
                print(f"  start-up run {i + 1} ({name}): first physics step {first:.2f} s, "
                      f"end to end {end:.2f} s", flush=True)
    print(f"results (median of {args.runs}; wall = summary.json's real-time factor, CPU = "
          "session time / CPU time of the flight; lockstep CPU: both processes, start-up "
          "included):")
    for mode, kind in cases:
        for name in roots:
            print("  " + _median_line(f"{mode:9s} {kind:6s} {name:8s}",
                                      results[(mode, kind, name)]))
    for name, runs in startup.items():
        print(f"  start-up {name:8s}: first physics step median "
              f"{statistics.median(r[0] for r in runs):.2f} s, `sitl run --duration 1` end "
              f"to end median {statistics.median(r[1] for r in runs):.2f} s; load "
              f"{min(r[2] for r in runs):.2f}-{max(r[2] for r in runs):.2f}")
    steps = sorted(physics_step_us() for _ in range(3))
    print(f"physics step: {steps[1]:.2f} µs of CPU (median of 3 × 50 000 steps)")
    if not args.no_components:
        print("components (µs of CPU per call, best of 5 replays of a recorded 10 s hover; "
              "ms per 30 s flight):")
        for name, (us, calls) in component_costs().items():
            print(f"  {name:52s} {us:8.2f} µs × {calls:6d} = {us * calls / 1000:6.1f} ms")
    print(f"machine: {describe()}")
    print("MAVLink encode + decode cost per message: benchmarks/bench_mavlink.py")
    return 0


if __name__ == "__main__":
    sys.exit(main())
