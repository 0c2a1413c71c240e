"""In-process session speed: real-time factor of the IDEAL-SENSOR paper hover, and component costs.

    .venv/bin/python benchmarks/bench_session.py [--runs 5] [--duration 30] [--no-components]

Flies the paper hover with the **ideal position sensor** (`session.position_source = "ideal"`:
truth + noise every 55 ms, fixed latency; the default source is the stereo vision path, which
`benchmarks/bench_vision.py` measures) at 1 kHz physics, seed 7, on one core, several times,
and prints the median (and spread) of the real-time factor (simulated time / wall time, as in
`summary.json`). The process CPU time of each run is printed beside it: on a shared or
oversubscribed host the wall figure carries the host's contention, the CPU figure much less.

Then the cost of the pieces, each replayed alone on the inputs it saw in a recorded hover:
the plant step, the IMU sample, MCU1's attitude filter update and mixer, MCU2's position
filter (update + extrapolation) and one CAN frame through the python-can wire.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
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
    out["CAN frame (send + python-can virtual bus + receive)"] = (_best_us(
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--no-components", action="store_true",
                    help="skip the per-component replays")
    ap.add_argument("--stereo-runs", type=int, default=0,
                    help="in-process STEREO (default config) hovers to time; 0 = none")
    ap.add_argument("--lockstep-runs", type=int, default=3,
                    help="lockstep two-process sessions (stereo vision) to time; 0 = none")
    args = ap.parse_args()
    steal = _steal_share()
    print(f"machine: {describe()}"
          + (f", hypervisor steal {steal * 100:.0f}%" if steal is not None else ""))
    print(f"scenario: paper hover, IDEAL POSITION SENSOR ({IDEAL_SENSOR}), seed 7, "
          f"{args.duration:.0f} s at 1 kHz physics, pid {os.getpid()}")
    rtf, cpu_rtf = [], []
    for i in range(args.runs):
        s = InProcessSession(hover_config(args.duration), None)
        c0 = time.process_time()
        summary = s.run()
        cpu = time.process_time() - c0
        assert summary["position_source"] == "ideal"
        rtf.append(summary["real_time_factor"])
        cpu_rtf.append(summary["sim_time_s"] / cpu if cpu > 0 else float("inf"))
        print(f"  run {i + 1}: {rtf[-1]:.1f}x real time (CPU {cpu_rtf[-1]:.1f}x), "
              f"rms_xy {summary['hover']['rms_xy_m'] * 1000:.1f} mm")
    steps = sorted(physics_step_us() for _ in range(3))
    print(f"inprocess ideal-sensor hover, {args.duration:.0f} s at 1 kHz physics: "
          f"real-time factor median {statistics.median(rtf):.1f}x "
          f"(min {min(rtf):.1f}x, max {max(rtf):.1f}x, {args.runs} runs; "
          f"on process CPU time: median {statistics.median(cpu_rtf):.1f}x)")
    print(f"physics step: {steps[1]:.2f} µs of CPU (median of 3 × 50 000 steps)")
    if not args.no_components:
        print("components (µs of CPU per call, best of 5 replays of a recorded 10 s hover; "
              "ms per 30 s flight):")
        for name, (us, calls) in component_costs().items():
            print(f"  {name:52s} {us:8.2f} µs × {calls:6d} = {us * calls / 1000:6.1f} ms")
    if args.stereo_runs:
        srtf, scpu = [], []
        for _ in range(args.stereo_runs):
            cfg = load_config(overrides=[f"session.duration_s={args.duration}",
                                         "session.seed=7"])
            c0 = time.process_time()
            s3 = InProcessSession(cfg, None).run()
            cpu = time.process_time() - c0
            assert s3["position_source"] != "ideal"
            srtf.append(s3["real_time_factor"])
            scpu.append(s3["sim_time_s"] / cpu if cpu > 0 else float("inf"))
        print(f"inprocess STEREO hover (default config), {args.duration:.0f} s: real-time "
              f"factor median {statistics.median(srtf):.1f}x "
              f"({args.stereo_runs} runs: {', '.join(f'{x:.1f}' for x in srtf)}; on process "
              f"CPU time: median {statistics.median(scpu):.1f}x)")
    if args.lockstep_runs:
        import tempfile
        from pathlib import Path as _P

        from tools.two_process import run_two_process

        lrtf = []
        for _ in range(args.lockstep_runs):
            with tempfile.TemporaryDirectory() as d:
                s2 = run_two_process("lockstep", _P(d), None,
                                     [f"session.duration_s={args.duration}", "session.seed=7"],
                                     gcs="")
            lrtf.append(s2["real_time_factor"])
            ls = s2.get("lockstep")  # the lookahead's figures (issue 17), when reported
            if ls:
                print(f"  lockstep run: {lrtf[-1]:.1f}x real time; the vehicle's CPU "
                      f"{ls['vehicle_cpu_s']:.2f} s ({s2['sim_time_s'] / ls['vehicle_cpu_s']:.1f}x"
                      f"), waiting for DONEs {ls['done_wait_s']:.2f} s; "
                      f"{ls['dones_deferred']} of {ls['records']} DONEs deferred; "
                      f"load {os.getloadavg()[0]:.1f}")
        print(f"lockstep (vehicle + ground station, stereo vision, UDP modem), "
              f"{args.duration:.0f} s: real-time factor median {statistics.median(lrtf):.1f}x "
              f"({args.lockstep_runs} runs: {', '.join(f'{x:.1f}' for x in lrtf)}; "
              f"load {os.getloadavg()[0]:.1f})")
    print("MAVLink encode + decode cost per message: benchmarks/bench_mavlink.py")
    return 0


if __name__ == "__main__":
    sys.exit(main())
