"""Soak: an hour of simulated flight in one process — does memory grow, do the rates drift?

    .venv/bin/python benchmarks/bench_soak.py [--duration 3600] [--source stereo|ideal]
        [--memory tracemalloc|rss] [--sample 60] [--window 600] [--out DIR]

Flies the paper hover in-process (`InProcessSession`, `SimClock`, seed 7, writing its session
directory like `sitl run`) and every `--sample` simulated seconds records the process's memory:
the resident set size from /proc (the default: free, though allocator caching blurs it) or
`tracemalloc`'s current traced size (every Python and numpy allocation, exact — but it slows
this workload ~20×, so only for short runs), plus `sys.getallocatedblocks()` (live Python
objects: what a per-event list of records grows).
It prints, per `--window` of simulated time:

- memory (mean of that window's samples), and at the end the growth of the last window's mean
  over the first's and the least-squares slope after the first window, in KiB/h;
- the achieved rate of every recorded task over the window (releases / time between the last
  releases at the window's two edges) and its drift from nominal in ppm (0 on SimClock: rates
  follow absolute deadlines);
- the hover figures of the window on ground truth: rms_xy, rms_z, max tilt.

What used to grow without bound — a record per scheduler release, per link message, per truth
row, per fix — is kept for the last two minutes only and folded into exact statistics before
that (`protocol/stats.py`, docs/soak.md), so a long session's `timing.json` is complete while
its memory stays flat.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import tempfile
import time
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from protocol.clock import s_to_us  # noqa: E402
from protocol.stats import HoverAccumulator  # noqa: E402
from tools.config import load_config  # noqa: E402
from tools.session import InProcessSession  # noqa: E402


def rss_bytes() -> int:
    """Resident set size of this process (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return 0


class _TeeHover:
    """Feeds the session's own hover accumulator and the current window's."""

    def __init__(self, whole: HoverAccumulator, make: Any) -> None:
        self.whole = whole
        self.make = make
        self.window = make()

    def add(self, t_s: float, pos: Any, theta: float, phi: float) -> None:
        self.whole.add(t_s, pos, theta, phi)
        self.window.add(t_s, pos, theta, phi)

    def figures(self) -> dict[str, Any]:
        return self.whole.figures()

    def next_window(self) -> dict[str, Any]:
        figs = self.window.figures()
        self.window = self.make()
        return figs


@dataclass
class SoakResult:
    """What a soak run measured (times in simulated s, memory in bytes)."""

    duration_s: float
    source: str
    memory: str
    wall_s: float = 0.0
    samples_t: list[float] = field(default_factory=list)
    samples_mem: list[int] = field(default_factory=list)
    samples_rss: list[int] = field(default_factory=list)
    samples_blocks: list[int] = field(default_factory=list)  # sys.getallocatedblocks()
    windows: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    session: Any = None  # the InProcessSession, after its run

    def window_mean(self, t0: float, t1: float) -> float:
        m = [v for t, v in zip(self.samples_t, self.samples_mem, strict=True) if t0 < t <= t1]
        return float(np.mean(m)) if m else math.nan

    def slope_kib_per_h(self, after_s: float) -> float:
        """Least-squares slope of memory against simulated time after `after_s`."""
        t = np.array([t for t in self.samples_t if t > after_s])
        m = np.array([v for t, v in zip(self.samples_t, self.samples_mem, strict=True)
                      if t > after_s], dtype=float)
        if len(t) < 2:
            return math.nan
        return float(np.polyfit(t, m, 1)[0]) * 3600.0 / 1024.0


def soak(duration_s: float, source: str = "stereo", memory: str = "rss",
         sample_s: float = 60.0, window_s: float = 600.0, out: Path | None = None,
         overrides: list[str] | None = None) -> SoakResult:
    """Fly `duration_s` in-process, sampling memory and per-window rates and hover figures."""
    cfg = load_config(overrides=[f"session.duration_s={duration_s}",
                                 f'session.position_source="{source}"', "session.seed=7",
                                 *(overrides or [])])
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="soak-")
        out = Path(tmp.name)
    res = SoakResult(duration_s, source, memory)
    if memory == "tracemalloc":
        tracemalloc.start()
    try:
        sess = InProcessSession(cfg, out)
        sched, vehicle = sess.sched, sess.vehicle
        sc = cfg.scenario
        tee = _TeeHover(vehicle.probe.truth.hover, lambda: HoverAccumulator(
            sc.setpoint_m, 0.0, cfg.session.settle_tolerance_m))
        vehicle.probe.truth.hover = tee  # type: ignore[assignment]
        nominal = {name: t.period_us for name, t in sched.tasks.items() if t.records is not None}
        trig = cfg.camera.period_us if source == "stereo" else cfg.ideal_sensor.period_us
        nominal = {k: (v if v is not None else trig) for k, v in nominal.items()}

        def edge() -> dict[str, tuple[int, int]]:
            return {name: (len(t.records), t.records.start[-1] if t.records.start else 0)
                    for name, t in sched.tasks.items() if t.records is not None}

        wall0 = time.perf_counter()
        last_edge, win_start = edge(), 0.0
        steps = int(round(duration_s / sample_s))
        for k in range(1, steps + 1):
            t = k * sample_s
            sched.run_until(s_to_us(t))
            gc.collect()
            res.samples_t.append(t)
            res.samples_mem.append(tracemalloc.get_traced_memory()[0]
                                   if memory == "tracemalloc" else rss_bytes())
            res.samples_rss.append(rss_bytes())
            res.samples_blocks.append(sys.getallocatedblocks())
            if t - win_start >= window_s - 1e-9 or k == steps:
                e = edge()
                rates = {}
                for name, (n1, s1) in e.items():
                    n0, s0 = last_edge.get(name, (0, 0))
                    if n0 == 0:  # the first window: from the first release on
                        first = sched.tasks[name].records.first_start()
                        n0, s0 = 1, first if first is not None else 0
                    hz = (n1 - n0) * 1e6 / (s1 - s0) if s1 > s0 else 0.0
                    nom = nominal[name]
                    rates[name] = (hz, (hz * nom / 1e6 - 1.0) * 1e6 if hz else math.nan)
                res.windows.append({"t0": win_start, "t1": t, "rates": rates,
                                    "mem": res.window_mean(win_start, t),
                                    "rss": float(np.mean([r for tt, r in zip(
                                        res.samples_t, res.samples_rss, strict=True)
                                        if win_start < tt <= t])),
                                    "blocks": float(np.mean([b for tt, b in zip(
                                        res.samples_t, res.samples_blocks, strict=True)
                                        if win_start < tt <= t])),
                                    "hover": tee.next_window()})
                last_edge, win_start = e, t
        res.summary = sess.run()  # nothing left to fly: closes the logs, writes the directory
        res.wall_s = time.perf_counter() - wall0
        res.session = sess
    finally:
        if memory == "tracemalloc":
            tracemalloc.stop()
        if tmp is not None:
            tmp.cleanup()
    return res


def report(res: SoakResult, window_s: float) -> None:
    """Print the per-window table and the memory and drift verdicts."""
    names = list(res.windows[0]["rates"]) if res.windows else []
    print(f"soak: {res.duration_s:.0f} s simulated, position source {res.source}, in "
          f"{res.wall_s:.0f} s wall ({res.duration_s / res.wall_s:.1f}x real time), memory by "
          f"{res.memory}")
    print("window (s)    mem MiB  rss MiB  kblocks  rms_xy mm rms_z mm tilt°  "
          + "  ".join(f"{n} Hz (ppm)" for n in names))
    for w in res.windows:
        h = w["hover"]
        print(f"{w['t0']:5.0f}–{w['t1']:5.0f}  {w['mem'] / 2**20:8.2f} {w['rss'] / 2**20:8.1f} "
              f"{w['blocks'] / 1e3:8.1f}  "
              f"{h['rms_xy_m'] * 1e3:8.2f} {h['rms_z_m'] * 1e3:8.2f} {h['max_tilt_deg']:5.2f}  "
              + "  ".join(f"{hz:.6f} ({ppm:+.2f})" for hz, ppm in w["rates"].values()))
    first, last = res.windows[0], res.windows[-1]
    growth = (last["mem"] - first["mem"]) / 1024
    print(f"memory: first window {first['mem'] / 2**20:.2f} MiB, last {last['mem'] / 2**20:.2f}"
          f" MiB: growth {growth:+.0f} KiB; slope after the first window "
          f"{res.slope_kib_per_h(window_s):+.0f} KiB/h, over the second half "
          f"{res.slope_kib_per_h(res.duration_s / 2):+.0f} KiB/h (whole run "
          f"{res.slope_kib_per_h(0.0):+.0f} KiB/h)")
    print(f"live Python blocks: first window {first['blocks']:.0f}, last {last['blocks']:.0f} "
          f"({last['blocks'] - first['blocks']:+.0f})")
    drift = max((abs(ppm) for w in res.windows for _, ppm in w["rates"].values()
                 if not math.isnan(ppm) and w is not res.windows[0]), default=0.0)
    print(f"rates: largest drift from nominal over the windows after the first: {drift:.3f} ppm")
    s = res.summary
    print(f"summary.json: hover rms_xy {s['hover']['rms_xy_m'] * 1e3:.2f} mm, rates "
          + ", ".join(f"{k} {v:.6f} Hz" for k, v in s["rates_hz"].items()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    ap.add_argument("--source", choices=["stereo", "ideal"], default="stereo")
    ap.add_argument("--memory", choices=["tracemalloc", "rss"], default="rss")
    ap.add_argument("--sample", type=float, default=60.0, help="memory sample period (sim s)")
    ap.add_argument("--window", type=float, default=600.0, help="report window (sim s)")
    ap.add_argument("--out", type=Path, help="keep the session directory here")
    args = ap.parse_args(argv)
    print(describe())
    res = soak(args.duration, args.source, args.memory, args.sample, args.window, args.out)
    report(res, args.window)
    return 0


if __name__ == "__main__":
    sys.exit(main())
