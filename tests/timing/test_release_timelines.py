"""The release timelines name what held a late release up (`benchmarks/timing_timeline.py`
on the records a wall-clock scheduler keeps): another task's release, a one-shot event, an
input handler that blocked in the coarse wait — each made to happen here on a real
`WallClock`, with lateness of several ms so that a loaded host cannot blur the cause.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.timing_timeline import classify
from protocol.clock import WallClock
from protocol.scheduler import ReleaseRecords, Scheduler


def rows(rec: ReleaseRecords) -> np.ndarray:
    return np.stack([np.frombuffer(a, dtype=np.int64) for a in (rec.planned, rec.start,
                                                                 rec.end)], axis=1)


def test_a_blocking_input_handler_long_task_and_event_are_each_named():
    clock = WallClock(spin_us=200)
    sched = Scheduler(clock)
    t0 = clock.now_us()
    loop = sched.add_periodic("loop", 20_000, lambda t: None, phase_us=t0 + 20_000)
    # A long release due 8 ms before the loop's 2nd deadline (40 ms), running 12 ms;
    # a one-shot event 5 ms before its 3rd (60 ms), running 8 ms.
    sched.add_periodic("long", 1_000_000, lambda t: time.sleep(0.012),
                       phase_us=t0 + 32_000)
    sched.at(t0 + 55_000, time.sleep, 0.008)
    blocked: list[int] = []

    def io_wait(timeout_s: float) -> None:
        # the handler of an input that blocks 15 ms, in the first wait 1–8 ms before the
        # 1st deadline (20 ms): that release starts ≥ 7 ms late
        now = clock.now_us() - t0
        if not blocked and 12_000 <= now < 19_000:
            blocked.append(now)
            time.sleep(0.015)
            return
        time.sleep(timeout_s)

    sched.io_wait = io_wait
    sched.run_until(t0 + 70_000)
    waits = rows(sched.long_waits)
    assert len(waits) >= 1 and (waits[:, 2] - waits[:, 1]).max() >= 15_000
    rel = {"loop": rows(loop.records), "long": rows(sched.tasks["long"].records),
           "deliveries": rows(sched.event_records), "input_handling": waits}
    late = {round((p - t0) / 20_000): (lateness, cause)
            for p, lateness, cause in classify(rel, np.zeros((0, 3), np.int64), "loop", 50)}
    assert blocked and late[1][1] == "held by input_handling" and late[1][0] > 5_000
    assert late[2][1] == "held by long" and late[2][0] > 2_000
    assert late[3][1] == "held by deliveries" and late[3][0] > 1_000


def test_a_per_computer_release_is_held_only_by_its_own_process(tmp_path):
    """In the per-computer topology each computer has a thread of its own: MCU2's lateral
    loop running across MCU1's deadline does not hold MCU1 up, MCU1's own late coarse wait
    does — and a task name two processes share is kept once per process."""
    from benchmarks.timing_timeline import load_processes
    from firmware_sim.timing_report import process_samples

    att = np.array([[20_000, 20_008, 20_300], [40_000, 41_500, 41_800]], np.int64)
    lateral = np.array([[39_000, 39_100, 42_000]], np.int64)
    parts = {
        "mcu1": {"releases_us/attitude_loop": att, "release_error_us/attitude_loop":
                 att[:, 1] - att[:, 0], "long_waits_us": np.array([[39_800, 37_900, 41_490]]),
                 "events_us": np.zeros((0, 3), np.int64),
                 "gc_passes_us": np.zeros((0, 3), np.int64)},
        "mcu2": {"releases_us/lateral_loop": lateral,
                 "events_us": np.array([[38_900, 38_900, 39_090]], np.int64)},
    }
    np.savez(tmp_path / "timing_samples.npz", **process_samples(parts))
    procs = load_processes(tmp_path)
    assert set(procs) == {"mcu1", "mcu2"}
    rel, gcp = procs["mcu1"]
    assert set(rel) == {"attitude_loop", "input_handling", "deliveries"}
    late = classify(rel, gcp, "attitude_loop", 50)
    assert late == [(40_000, 1_500, "held by input_handling")]
    rel2, gcp2 = procs["mcu2"]
    assert classify(rel2, gcp2, "lateral_loop", 50) == [(39_000, 100, "held by deliveries")]
    both = process_samples({"a": {"releases_us/x": att}, "b": {"releases_us/x": lateral}})
    assert sorted(both) == ["releases_us/x@a", "releases_us/x@b", "tasks@a", "tasks@b"]
    assert list(both["tasks@b"]) == ["x@b"] and (both["releases_us/x@b"] == lateral).all()
