"""timing.json's per-computer view (`per_computer`, each computer's tasks on its own clock)
and the merge of the timing dicts that the processes of one session write (`merge_timing`).
"""

from __future__ import annotations

import copy

import pytest

from firmware_sim.timing_report import (
    TimingMergeError,
    merge_timing,
    own_clock_figures,
    per_computer_timing,
    task_timing,
)
from protocol.clock import ClockView, SimClock
from protocol.scheduler import Scheduler, TaskSpec


def drifting_session() -> tuple[Scheduler, dict]:
    """Two computers on SimClock: mcu1 +150 ppm fast with a 7 ms offset, mcu2 exact."""
    sched = Scheduler(SimClock())
    fast = ClockView(offset_us=7000, drift_ppm=150.0)
    sched.add_table([
        TaskSpec("attitude_loop", lambda t: None, 20_000, view=fast, computer="mcu1"),
        TaskSpec("telemetry", lambda t: None, 100_000, computer="mcu2"),
    ])
    sched.run_until(60_000_000)
    return sched, task_timing(sched, 55_000)


def test_each_computer_is_measured_on_its_own_clock():
    sched, tasks = drifting_session()
    # Against session time the fast MCU's loop runs 150 ppm fast (timing.json `tasks`) …
    assert tasks["attitude_loop"]["rate_error_ppm"] == pytest.approx(150.0, abs=0.5)
    per = per_computer_timing(sched, tasks, process=None)
    assert set(per) == {"mcu1", "mcu2"}
    assert per["mcu1"]["clock"] == {"offset_us": 7000, "drift_ppm": 150.0}
    # … and keeps its rate on its own clock, which is what the MCU itself would measure.
    own = per["mcu1"]["tasks"]["attitude_loop"]
    assert own["rate_error_ppm"] == pytest.approx(0.0, abs=0.5)
    assert own["releases"] == tasks["attitude_loop"]["releases"] > 2900
    assert per["mcu2"]["tasks"]["telemetry"]["rate_error_ppm"] == pytest.approx(0.0, abs=0.1)
    assert "attitude_loop" not in per["mcu2"]["tasks"]


def test_own_clock_figures_by_hand():
    task = {"kind": "periodic", "releases": 10, "rate_error_ppm": 250.0, "missed": 0,
            "overruns": 1, "release_error_us": {"p50": 10.0, "p99": 100.0, "max": None}}
    f = own_clock_figures(task, 100.0)
    assert f["rate_error_ppm"] == pytest.approx((1.00025 / 1.0001 - 1) * 1e6)  # ≈ 150
    assert f["release_error_us"] == {"p50": pytest.approx(10.001),
                                     "p99": pytest.approx(100.01), "max": None}
    assert f["overruns"] == 1


def process_part(role: str, computers: dict[str, dict], tasks: dict, sim_time_s: float,
                 mode: str = "realtime") -> dict:
    """A timing dict as one process of a per-computer session writes it."""
    proc = {"role": role, "pid": hash(role) % 10000, "scheduler": "fifo", "warnings": []}
    return {"schema": 1, "process": proc, "mode": mode, "clock": "wall", "sim_time_s": sim_time_s,
            "tasks": tasks,
            "links": {f"{role}_link": {"messages": 1}, "can": {"messages": 2}},
            "per_computer": {c: {"process": proc, "clock": {"offset_us": 0, "drift_ppm": d},
                                 "tasks": {n: {"releases": 1} for n in ts}}
                             for c, (d, ts) in computers.items()},
            "computers": {c: {"configured_drift_ppm": d} for c, (d, _) in computers.items()}}


def four_processes() -> list[dict]:
    return [
        process_part("plant", {"simulator": (0.0, ["physics"]), "imu": (0.0, ["imu"])},
                     {"physics": {"computer": "simulator"}, "imu": {"computer": "imu"},
                      "log_flush": {"computer": "simulator"}}, 60.0),
        process_part("mcu1", {"mcu1": (50.0, ["attitude_loop"])},
                     {"attitude_loop": {"computer": "mcu1"}}, 59.9),
        process_part("mcu2", {"mcu2": (-20.0, ["lateral_loop", "telemetry"])},
                     {"lateral_loop": {"computer": "mcu2"}, "telemetry": {"computer": "mcu2"},
                      "log_flush": {"computer": "mcu2"}}, 60.0),
    ]


def test_merge_keeps_every_computer_from_the_process_that_ran_it():
    parts = four_processes()
    m = merge_timing(copy.deepcopy(parts))
    assert m["topology"] == "per_computer" and m["mode"] == "realtime"
    assert set(m["per_computer"]) == {"simulator", "imu", "mcu1", "mcu2"}
    assert m["per_computer"]["mcu1"]["process"]["role"] == "mcu1"
    assert m["per_computer"]["imu"]["process"]["role"] == "plant"
    assert m["per_computer"]["mcu2"]["tasks"].keys() == {"lateral_loop", "telemetry"}
    assert m["sim_time_s"] == 60.0
    # a task name two processes both have is kept for each, named by its computer
    assert {"log_flush@simulator", "log_flush@mcu2", "attitude_loop", "physics"} <= \
        set(m["tasks"]) and "log_flush" not in m["tasks"]
    assert set(m["links"]) == {"plant_link", "mcu1_link", "mcu2_link", "can@plant",
                               "can@mcu1", "can@mcu2"}  # a link both ends report: by role
    assert "process" not in m  # each process's own block stays in its computers' blocks
    assert m["computers"]["mcu2"]["configured_drift_ppm"] == -20.0
    # the order of the parts does not matter for the per-computer view
    assert merge_timing(copy.deepcopy(parts[::-1]))["per_computer"] == m["per_computer"]


def test_merge_refuses_what_cannot_be_one_session():
    parts = four_processes()
    twice = parts + [process_part("mcu1b", {"mcu1": (0.0, ["attitude_loop"])}, {}, 60.0)]
    with pytest.raises(TimingMergeError, match="computer 'mcu1' is reported by processes 1 "
                                               "and 3"):
        merge_timing(twice)
    mixed = parts[:2] + [process_part("mcu2", {"mcu2": (0.0, [])}, {}, 60.0,
                                      mode="lockstep")]
    with pytest.raises(TimingMergeError, match="disagree on 'mode'"):
        merge_timing(mixed)
    with pytest.raises(TimingMergeError, match="no timing"):
        merge_timing([])


def test_one_process_merges_to_itself():
    sched, tasks = drifting_session()
    part = {"schema": 1, "mode": "inprocess", "clock": "sim", "sim_time_s": 60.0,
            "tasks": tasks, "links": {}, "computers": {},
            "per_computer": per_computer_timing(sched, tasks, None)}
    m = merge_timing([copy.deepcopy(part)], topology="vehicle_process")
    assert m["tasks"] == part["tasks"] and m["per_computer"] == part["per_computer"]
