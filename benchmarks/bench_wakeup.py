"""The host's share of a realtime release error, from first principles (docs/timing.md).

    .venv/bin/python benchmarks/bench_wakeup.py [--n 2000]

Measures, under SCHED_OTHER and then (where the host allows) SCHED_FIFO:
- the wake-up lateness of a 2 ms `time.sleep` and of a 2 ms `select` on a UDP socket (the
  scheduler's coarse waits) — what a deadline would see without a spin;
- a context switch: a byte ping-ponged over two pipes between two processes on one CPU
  (half the round trip: two syscalls and one switch);
- the scheduler's own cost: the release error of a no-op 1 kHz task on `WallClock` with the
  configured spin (`spin_us` 0, i.e. sleep only, and 200 µs) — what the spin buys;
- a bare Python call of a no-op task and one `Scheduler._release` of it.
Every figure: p50 / p99 / max µs, with the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from protocol.clock import WallClock  # noqa: E402
from protocol.scheduler import Scheduler  # noqa: E402


def figures(us: np.ndarray | list[float]) -> str:
    a = np.asarray(us, dtype=float)
    return (f"p50 {np.percentile(a, 50):7.1f}  p99 {np.percentile(a, 99):8.1f}  max "
            f"{a.max():8.1f} µs")


def sleep_lateness(n: int, period_s: float = 0.002) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        due = time.monotonic_ns() + int(period_s * 1e9)
        time.sleep(period_s)
        out[i] = (time.monotonic_ns() - due) / 1000
    return out


def select_lateness(n: int, period_s: float = 0.002) -> np.ndarray:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    out = np.empty(n)
    for i in range(n):
        due = time.monotonic_ns() + int(period_s * 1e9)
        select.select([s], [], [], period_s)
        out[i] = (time.monotonic_ns() - due) / 1000
    s.close()
    return out


def context_switch_us(n: int) -> np.ndarray:
    """Half the round trip of one byte between two processes pinned to one CPU."""
    a_r, b_w = os.pipe()
    b_r, a_w = os.pipe()
    cpu = min(os.sched_getaffinity(0))
    pid = os.fork()
    if pid == 0:
        os.sched_setaffinity(0, {cpu})
        for _ in range(n):
            os.read(a_r, 1)
            os.write(a_w, b"x")
        os._exit(0)
    keep = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    out = np.empty(n)
    try:
        for i in range(n):
            t0 = time.perf_counter_ns()
            os.write(b_w, b"x")
            os.read(b_r, 1)
            out[i] = (time.perf_counter_ns() - t0) / 2000
    finally:
        os.sched_setaffinity(0, keep)
        os.waitpid(pid, 0)
        for fd in (a_r, b_w, b_r, a_w):
            os.close(fd)
    return out


def scheduler_release_error(spin_us: int, seconds: float = 2.0) -> np.ndarray:
    clock = WallClock(spin_us=spin_us)
    sched = Scheduler(clock)
    task = sched.add_periodic("noop", 1000, lambda t: None, phase_us=clock.now_us() + 5000)
    sched.run_until(clock.now_us() + int(seconds * 1e6))
    rec = task.records
    return np.abs(np.frombuffer(rec.start, dtype=np.int64)
                  - np.frombuffer(rec.planned, dtype=np.int64)).astype(float)


def python_costs(n: int = 20000) -> tuple[float, float]:
    """(a no-op call, one `Scheduler._release` of a no-op task) in µs, the median of 5."""
    from protocol.clock import SimClock

    def noop(t: int) -> None:
        return None

    calls, releases = [], []
    for _ in range(5):
        t0 = time.perf_counter_ns()
        for i in range(n):
            noop(i)
        calls.append((time.perf_counter_ns() - t0) / n / 1000)
        sched = Scheduler(SimClock())
        task = sched.add_periodic("noop", 1000, noop)
        t0 = time.perf_counter_ns()
        for i in range(n):
            sched._release(task, i * 1000, i * 1000)
        releases.append((time.perf_counter_ns() - t0) / n / 1000)
    return float(np.median(calls)), float(np.median(releases))


def measure(label: str, n: int) -> None:
    print(f"-- {label} (load {os.getloadavg()[0]:.2f})")
    print(f"  sleep 2 ms wake-up lateness        {figures(sleep_lateness(n))}")
    print(f"  select 2 ms wake-up lateness       {figures(select_lateness(n))}")
    print(f"  context switch (pipe ping-pong/2)  {figures(context_switch_us(10 * n))}")
    for spin in (0, 200, 1000):
        e = scheduler_release_error(spin)
        print(f"  1 kHz no-op release, spin {spin:4} µs  {figures(e)}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2000)
    args = ap.parse_args()
    print(f"machine: {describe()}")
    call_us, release_us = python_costs()
    print(f"a no-op Python call {call_us * 1000:.0f} ns; one Scheduler._release of it "
          f"{release_us:.2f} µs")
    measure("SCHED_OTHER", args.n)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(50))
    except OSError as e:
        print(f"-- SCHED_FIFO refused ({e.strerror}): not measured")
        return 0
    measure("SCHED_FIFO 50", args.n)
    print(f"machine: {describe()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
