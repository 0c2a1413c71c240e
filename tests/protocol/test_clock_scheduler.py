"""Clocks and the rate scheduler: integer-µs time that never runs backwards, per-computer clock
views that invert exactly, and releases at exactly phase + k·period (absolute deadlines)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from protocol.clock import ClockView, SimClock, WallClock, s_to_us, us_to_s
from protocol.scheduler import (
    PRIO_CONTROL,
    PRIO_DELIVERY,
    PRIO_LOG,
    PRIO_PHYSICS,
    PRIO_SENSOR,
    Scheduler,
)

HOUR_US = 3_600_000_000


# -- clocks ---------------------------------------------------------------------------------
def test_s_us_conversions_round_to_nearest() -> None:
    assert s_to_us(0.055) == 55_000
    assert s_to_us(1.0000004) == 1_000_000
    assert s_to_us(1.0000006) == 1_000_001
    assert us_to_s(20_000) == 0.02


def test_simclock_never_goes_backwards() -> None:
    c = SimClock(start_us=500)
    assert c.now_us() == 500
    assert c.sleep_until(1_000) == 1_000
    assert c.sleep_until(200) == 1_000  # a deadline in the past does not rewind
    assert c.now_us() == 1_000
    rng = np.random.default_rng(1)
    last = c.now_us()
    for t in rng.integers(0, 10**9, 2000):
        reached = c.sleep_until(int(t))
        assert reached >= last
        assert reached >= t
        assert isinstance(reached, int)
        last = reached


def test_wallclock_sleep_until_reaches_deadline() -> None:
    c = WallClock()
    for wait_us in (0, 300, 2_000, 5_000):
        t0 = time.monotonic()
        deadline = c.now_us() + wait_us
        reached = c.sleep_until(deadline)
        elapsed_us = (time.monotonic() - t0) * 1e6
        assert reached >= deadline
        assert c.now_us() >= deadline
        # Generous bound: a loaded CI host may be late, but not by 50 ms.
        assert elapsed_us < wait_us + 50_000
        assert reached - deadline < 50_000
    # A deadline in the past returns at once.
    now = c.now_us()
    assert c.sleep_until(now - 10_000) >= now


def test_wallclock_is_monotonic() -> None:
    c = WallClock()
    readings = [c.now_us() for _ in range(10_000)]
    assert all(b >= a for a, b in zip(readings, readings[1:], strict=False))


VIEWS = [
    ClockView(),
    ClockView(offset_us=12_345),
    ClockView(offset_us=-777),
    ClockView(drift_ppm=100.0),
    ClockView(drift_ppm=-100.0),
    ClockView(offset_us=4_321, drift_ppm=100.0),
    ClockView(offset_us=-9_999, drift_ppm=-100.0),
    ClockView(offset_us=50, drift_ppm=37.5),
]


def _sample_times() -> list[int]:
    rng = np.random.default_rng(42)
    ts = [0, 1, 9_999, 10_000, 10_001, 1_000_000, HOUR_US - 1, HOUR_US]
    ts += [int(t) for t in rng.integers(0, HOUR_US, 3000)]
    return ts


@pytest.mark.parametrize("view", VIEWS, ids=repr)
def test_clockview_local_is_offset_plus_drift(view: ClockView) -> None:
    """local = offset + session·(1 + drift), floored to whole µs."""
    for t in _sample_times():
        exact = view.offset_us + t + t * view.drift_ppm / 1e6
        assert exact - 1 < view.local_us(t) <= exact + 1e-6
    # Over one hour a ±100 ppm crystal is ±360 ms off.
    if view.drift_ppm:
        assert view.local_us(HOUR_US) - view.offset_us - HOUR_US == int(
            HOUR_US * view.drift_ppm / 1e6)


@pytest.mark.parametrize("view", VIEWS, ids=repr)
def test_clockview_session_us_is_exact_inverse(view: ClockView) -> None:
    """session_us(L) is the earliest session µs whose local time has reached L."""
    for t in _sample_times():
        local = view.local_us(t)
        s = view.session_us(local)
        # The earliest session time showing this local reading: never after t, same reading.
        assert s <= t
        assert view.local_us(s) == local
        assert view.local_us(s - 1) < local
        if view.drift_ppm >= 0:
            # Local time is strictly increasing: the inverse is exact.
            assert s == t
        else:
            # A slow crystal repeats one local µs every 1/|drift| µs: at most 1 µs early.
            assert t - s <= 1
    # Arbitrary local readings (also ones skipped by a fast crystal).
    rng = np.random.default_rng(7)
    for local in rng.integers(0, HOUR_US, 2000):
        local = int(local)
        s = view.session_us(local)
        assert view.local_us(s) >= local
        if s > 0:
            assert view.local_us(s - 1) < local


# -- the scheduler ------------------------------------------------------------------------
def test_periodic_releases_at_exact_absolute_deadlines_over_600_s() -> None:
    clock = SimClock()
    sched = Scheduler(clock)
    seen: dict[str, list[int]] = {"fast": [], "imu": [], "camera": []}
    clock_at_call: list[bool] = []

    def make(name: str):
        def fn(now: int) -> None:
            seen[name].append(now)
            clock_at_call.append(clock.now_us() == now)
        return fn

    spec = {"fast": (1000, 0), "imu": (20_000, 3_000), "camera": (55_000, 7_777)}
    for name, (period, phase) in spec.items():
        sched.add_periodic(name, period, make(name), phase_us=phase)
    t_end = 600_000_000
    sched.run_until(t_end)
    assert clock.now_us() == t_end
    assert all(clock_at_call)
    for name, (period, phase) in spec.items():
        n = (t_end - phase) // period + 1
        expected = phase + period * np.arange(n, dtype=np.int64)
        rec = sched.tasks[name].records
        planned = np.frombuffer(rec.planned, dtype=np.int64)
        start = np.frombuffer(rec.start, dtype=np.int64)
        assert len(rec) == n
        # A long run keeps the newest records raw and folds the rest into exact statistics
        # (bounded memory, protocol.stats): the raw tail is the end of the grid, the folded
        # releases all started on their planned time, and `seen` has every release.
        np.testing.assert_array_equal(planned, expected[n - len(planned):])
        np.testing.assert_array_equal(start, planned)  # SimClock: start == planned
        if rec.folded is not None:
            assert rec.folded.error_us.values.tolist() == [0]
            assert rec.folded_n + len(planned) == n
        np.testing.assert_array_equal(np.asarray(seen[name]), expected)
        assert sched.tasks[name].missed == 0
        assert sched.tasks[name].overruns == 0
        assert sched.achieved_rate_hz(name) == pytest.approx(1e6 / period, rel=1e-12)


def test_first_release_after_a_late_add_keeps_the_phase_grid() -> None:
    clock = SimClock(start_us=1_234_567)
    sched = Scheduler(clock)
    got: list[int] = []
    sched.add_periodic("t", 20_000, got.append, phase_us=3_000)
    sched.run_until(1_400_000)
    assert got[0] == 1_243_000  # first deadline 3000 + k·20000 at or after now
    assert all((t - 3_000) % 20_000 == 0 for t in got)
    assert np.all(np.diff(got) == 20_000)


def test_drifting_view_task_rate_is_100_ppm_fast() -> None:
    clock = SimClock()
    sched = Scheduler(clock)
    view = ClockView(offset_us=2_500, drift_ppm=100.0)
    sched.add_periodic("mcu", 20_000, lambda t: None, phase_us=3_000, view=view)
    sched.add_periodic("ref", 20_000, lambda t: None, phase_us=3_000)
    sched.run_until(600_000_000)
    rate = sched.achieved_rate_hz("mcu")
    ref = sched.achieved_rate_hz("ref")
    assert ref == pytest.approx(50.0, rel=1e-12)
    assert (rate / 50.0 - 1.0) * 1e6 == pytest.approx(100.0, abs=1.0)
    # Every release happens when the MCU's own clock reaches phase + k·period (its deadline),
    # not a µs later; a fast crystal may skip the exact reading, never the deadline.
    rec = sched.tasks["mcu"].records
    # (Releases older than 2 minutes are folded into statistics: check the raw tail.)
    deadlines = 3_000 + 20_000 * np.arange(rec.folded_n, len(rec))
    for t, deadline in zip(rec.start, deadlines, strict=True):
        assert view.local_us(t) >= deadline
        assert view.local_us(t - 1) < deadline
    # 600 s on a +100 ppm crystal: the MCU's loop ran 600 s × 50 Hz × 1e-4 = 3 releases more.
    assert len(rec) - len(sched.tasks["ref"].records) == 3


def test_triggered_task_runs_at_trigger_time_with_payload() -> None:
    clock = SimClock()
    sched = Scheduler(clock)
    got: list[tuple[int, object, int]] = []
    task = sched.add_triggered("lateral", lambda t, p: got.append((t, p, clock.now_us())))
    sched.trigger(task, 95_000, {"fix": 2})
    sched.trigger(task, 40_000, {"fix": 1})
    sched.trigger(task, 150_000, None)
    sched.run_until(100_000)
    assert got == [(40_000, {"fix": 1}, 40_000), (95_000, {"fix": 2}, 95_000)]
    sched.run_until(200_000)
    assert got[-1] == (150_000, None, 150_000)
    rec = task.records
    assert list(rec.planned) == [40_000, 95_000, 150_000]
    assert list(rec.start) == list(rec.planned)


def test_one_shot_event_runs_once_at_its_time() -> None:
    clock = SimClock()
    sched = Scheduler(clock)
    got: list[tuple[int, str]] = []
    sched.at(2_257, lambda s: got.append((clock.now_us(), s)), "frame")
    sched.run_until(10_000)
    sched.run_until(20_000)
    assert got == [(2_257, "frame")]


def test_same_instant_runs_in_priority_order() -> None:
    clock = SimClock()
    sched = Scheduler(clock)
    order: list[tuple[int, str]] = []
    # Added in the worst order: the priorities, not insertion, must decide.
    sched.add_periodic("log", 10_000, lambda t: order.append((t, "log")), priority=PRIO_LOG)
    sched.add_periodic("control", 10_000, lambda t: order.append((t, "control")),
                       priority=PRIO_CONTROL)
    sched.add_periodic("sensor", 10_000, lambda t: order.append((t, "sensor")),
                       priority=PRIO_SENSOR)
    sched.add_periodic("physics", 10_000, lambda t: order.append((t, "physics")),
                       priority=PRIO_PHYSICS)
    for k in range(5):
        sched.at(k * 10_000, lambda t: order.append((t, "delivery")), k * 10_000,
                 priority=PRIO_DELIVERY)
    sched.run_until(40_000)
    want = ["physics", "delivery", "sensor", "control", "log"]
    assert [name for _, name in order] == want * 5
    assert [t for t, _ in order] == [k * 10_000 for k in range(5) for _ in want]
    assert PRIO_PHYSICS < PRIO_DELIVERY < PRIO_SENSOR < PRIO_CONTROL < PRIO_LOG


def test_equal_priority_ties_run_in_insertion_order() -> None:
    sched = Scheduler(SimClock())
    order: list[str] = []
    for name in ("b", "a", "c"):
        sched.add_periodic(name, 1_000, lambda t, n=name: order.append(n))
    sched.run_until(2_000)
    assert order == ["b", "a", "c"] * 3


def test_stop_ends_the_run_after_the_current_event() -> None:
    clock = SimClock()
    sched = Scheduler(clock)
    ran: list[int] = []

    def fn(t: int) -> None:
        ran.append(t)
        if t == 5_000:
            sched.stop()

    sched.add_periodic("t", 1_000, fn)
    sched.add_periodic("later", 1_000, lambda t: ran.append(-t), phase_us=500)
    sched.run_until(1_000_000)
    assert ran[-1] == 5_000
    assert max(ran) == 5_000
    assert clock.now_us() == 5_000  # the clock is not run on to the end
    sched.run_until(2_000_000)
    assert ran[-1] == 5_000


def test_duplicate_task_names_are_rejected() -> None:
    sched = Scheduler(SimClock())
    sched.add_periodic("imu", 20_000, lambda t: None)
    with pytest.raises(ValueError, match="imu"):
        sched.add_periodic("imu", 10_000, lambda t: None)
    with pytest.raises(ValueError, match="imu"):
        sched.add_triggered("imu", lambda t, p: None)
    sched.add_triggered("lateral", lambda t, p: None)
    with pytest.raises(ValueError, match="lateral"):
        sched.add_periodic("lateral", 10_000, lambda t: None)


@pytest.mark.parametrize("period", [0, -1, -20_000])
def test_nonpositive_period_is_rejected(period: int) -> None:
    sched = Scheduler(SimClock())
    with pytest.raises(ValueError, match="period"):
        sched.add_periodic("bad", period, lambda t: None)
    assert "bad" not in sched.tasks


def test_late_start_on_wallclock_is_recorded() -> None:
    """On WallClock the scheduler records when each release really started (start ≥ planned)."""
    clock = WallClock()
    sched = Scheduler(clock)
    base = clock.now_us() + 1_000
    sched.add_periodic("t", 2_000, lambda t: None, phase_us=base)
    sched.run_until(base + 10_000)
    rec = sched.tasks["t"].records
    assert len(rec) == 6
    assert list(rec.planned) == [base + 2_000 * k for k in range(6)]
    assert all(s >= p for s, p in zip(rec.start, rec.planned, strict=True))
    assert all(e >= s for e, s in zip(rec.end, rec.start, strict=True))


def _busy_table(batch: bool) -> tuple[Scheduler, list[tuple[int, str]]]:
    clock = SimClock()
    sched = Scheduler(clock)
    log: list[tuple[int, str]] = []
    sched.add_periodic("physics", 1_000, lambda t: log.append((t, "physics")), phase_us=1_000,
                       priority=PRIO_PHYSICS, batch=batch)
    sched.add_periodic("imu", 20_000, lambda t: log.append((t, "imu")), priority=PRIO_SENSOR)
    lateral = sched.add_triggered("lateral", lambda t, p: log.append((t, f"lateral{p}")))

    def camera(t: int) -> None:
        log.append((t, "camera"))
        sched.trigger(lateral, t + 40_000, t)  # a fix delivered 40 ms later
        sched.at(t + 2_257, lambda: log.append((clock.now_us(), "wire")))

    sched.add_periodic("camera", 55_000, camera, priority=PRIO_SENSOR)
    sched.add_periodic("mcu1", 20_000, lambda t: log.append((t, "mcu1")), phase_us=3_000,
                       view=ClockView(offset_us=17, drift_ppm=-100.0))
    return sched, log


def test_batched_physics_releases_keep_order_and_records() -> None:
    """`batch` only skips the queue: the flight of events and the records are unchanged."""
    a, log_a = _busy_table(batch=False)
    b, log_b = _busy_table(batch=True)
    for t_end in (123_456, 2_000_000, 10_000_000):
        a.run_until(t_end)
        b.run_until(t_end)
        assert log_a == log_b
        assert a.clock.now_us() == b.clock.now_us() == t_end
    for name in a.tasks:
        ra, rb = a.tasks[name].records, b.tasks[name].records
        assert list(ra.planned) == list(rb.planned)
        assert list(ra.start) == list(rb.start)
    assert len(b.tasks["physics"].records) == 10_000


def test_physics_on_demand_resumes_across_calls_and_after_a_stop() -> None:
    """On SimClock the physics step runs on demand (not through the queue) during
    `run_until`; between calls it is back in the queue, so `next_time_us` sees it and the
    next call (or a stopped session's resumption) carries on with the very next step."""
    a, log_a = _busy_table(batch=False)
    b, log_b = _busy_table(batch=True)
    lateral = b.tasks["lateral"]
    stop_at = [0]

    def stopper(t: int, p: object) -> None:  # a triggered release that stops the session
        log_b.append((t, f"lateral{p}"))
        if len(log_b) > 400 and not stop_at[0]:
            stop_at[0] = t
            b.stop()
    lateral.fn = stopper
    b.run_until(5_000_000)
    assert stop_at[0] and b.clock.now_us() == stop_at[0]  # stopped at the release
    assert b.next_time_us() is not None and b.next_time_us() <= stop_at[0] + 1_000
    b.stopped = False
    for t_end in (stop_at[0] + 777, 3_000_000, 3_000_000, 4_000_001):
        b.run_until(t_end)
    a.run_until(4_000_001)
    assert log_a == log_b
    assert list(a.tasks["physics"].records.planned) == list(b.tasks["physics"].records.planned)
    assert a.next_time_us() == b.next_time_us()


def test_two_batch_tasks_keep_the_queue_order() -> None:
    """With two on-demand tasks (not one plant) their steps interleave through the queue:
    the same order as without `batch`."""
    logs = []
    for batch in (False, True):
        sched = Scheduler(SimClock())
        log: list[tuple[int, str]] = []
        sched.add_periodic("p1", 1_000, lambda t, log=log: log.append((t, "p1")),
                           priority=PRIO_PHYSICS, batch=batch)
        sched.add_periodic("p2", 700, lambda t, log=log: log.append((t, "p2")),
                           priority=PRIO_PHYSICS, batch=batch)
        sched.add_periodic("s", 20_000, lambda t, log=log: log.append((t, "s")),
                           priority=PRIO_SENSOR)
        sched.run_until(200_000)
        logs.append(log)
    assert logs[0] == logs[1] and len(logs[0]) == 201 + 286 + 11


def test_batched_task_stops_with_the_scheduler() -> None:
    sched = Scheduler(SimClock())
    ran: list[int] = []

    def fn(t: int) -> None:
        ran.append(t)
        if t == 7_000:
            sched.stop()

    sched.add_periodic("physics", 1_000, fn, phase_us=1_000, batch=True)
    sched.run_until(1_000_000)
    assert ran == [1_000 * k for k in range(1, 8)]


def test_wallclock_physics_runs_on_demand_exactly_up_to_each_observation() -> None:
    """On WallClock the physics step (a `batch` task) runs on demand: every step, none
    skipped, and every event finds exactly the steps planned before it already run — the
    SimClock order — while input handled in `io_wait` may queue an event at any time."""
    clock = WallClock(spin_us=300, autostart=False)
    sched = Scheduler(clock)
    steps: list[int] = []
    seen: list[tuple[str, int, int]] = []  # (event, its planned time, physics steps run)
    sched.add_periodic("physics", 1_000, steps.append, phase_us=1_000, priority=PRIO_PHYSICS,
                       batch=True)
    sched.add_periodic("imu", 20_000, lambda t: seen.append(("imu", t, len(steps))),
                       phase_us=5_000, priority=PRIO_SENSOR)
    timeouts: list[float] = []

    def io_wait(timeout_s: float) -> None:
        timeouts.append(timeout_s)
        if len(timeouts) == 3:  # "a datagram arrived": its delivery 3.5 ms from now
            t = clock.now_us() + 3_500
            sched.at(t, lambda: seen.append(("delivery", t, len(steps))))

    sched.io_wait = io_wait
    clock.restart()
    sched.run_until(60_000)
    sched.run_until(100_000)  # a second call carries on where the first stopped
    assert steps == [1_000 * k for k in range(1, 101)]
    rec = sched.tasks["imu"].records
    assert list(rec.planned) == list(range(5_000, 100_001, 20_000))
    assert [e[2] for e in seen if e[0] == "imu"] == [t // 1_000 for t in rec.planned]
    (delivery,) = [e for e in seen if e[0] == "delivery"]
    assert delivery[2] == delivery[1] // 1_000  # physics caught up to it, not beyond
    assert sched.tasks["physics"].missed == 0
    assert all(s >= p for s, p in zip(rec.start, rec.planned, strict=True))
    # Waiting happens in io_wait (no polling task), in bounded slices.
    assert timeouts and max(timeouts) <= Scheduler.MAX_COARSE_WAIT_US / 1e6


# -- task tables, overruns apart from misses --------------------------------------------------
def test_a_task_table_enters_in_order_with_its_budgets_and_computers() -> None:
    from protocol.scheduler import TaskSpec

    sched = Scheduler(SimClock())
    log: list[tuple[str, int]] = []
    table = [TaskSpec("b", lambda t: log.append(("b", t)), 10_000, priority=PRIO_SENSOR,
                      budget_us=500, computer="mcu1"),
             TaskSpec("a", lambda t: log.append(("a", t)), 10_000, priority=PRIO_SENSOR),
             TaskSpec("fix", lambda t, p: log.append((p, t)), computer="mcu2")]
    tasks = sched.add_table(table)
    assert list(tasks) == ["b", "a", "fix"] and tasks["b"].budget_us == 500
    assert tasks["b"].computer == "mcu1" and tasks["fix"].period_us is None
    assert table[0].rate_hz() == 100.0 and table[2].triggered
    sched.trigger(tasks["fix"], 5_000, "payload")
    sched.run_until(10_000)
    # Equal time and priority: the table's order; the triggered release at its time.
    assert log == [("b", 0), ("a", 0), ("payload", 5_000), ("b", 10_000), ("a", 10_000)]
    # On SimClock a release takes no session time: never over budget.
    assert tasks["b"].overruns == 0 and tasks["b"].missed == 0
    with pytest.raises(ValueError, match="budget"):
        Scheduler(SimClock()).add(TaskSpec("x", lambda t: None, 1000, budget_us=0))


def test_over_budget_and_released_late_are_counted_apart() -> None:
    """On a wall clock: a release longer than its budget is an overrun (not a miss); a
    release that starts a period late is a miss (not an overrun, when within budget)."""
    from protocol.scheduler import TaskSpec

    sched = Scheduler(WallClock())
    slow_first = {"done": False}

    def long_once(t: int) -> None:  # 12 ms once: the next release starts ≥ 7 ms late
        if not slow_first["done"]:
            slow_first["done"] = True
            time.sleep(0.012)

    tasks = sched.add_table([
        TaskSpec("heavy", lambda t: time.sleep(0.003), 40_000, phase_us=2_000,
                 budget_us=1_000),
        TaskSpec("late", long_once, 5_000, phase_us=20_000, budget_us=50_000),
    ])
    sched.run_until(100_000)
    heavy, late = tasks["heavy"], tasks["late"]
    # Every heavy release slept 3 ms against a 1 ms budget: each one an overrun.
    assert heavy.overruns == len(heavy.records) >= 2
    # The late task's second release came after its following deadline: missed, and never
    # an overrun (12 ms is within its 50 ms budget).
    assert late.missed >= 1 and late.overruns == 0


def test_events_entered_later_take_the_places_reserved_earlier() -> None:
    """Lockstep's deferred DONE (issue 17): events entered after other events, in places
    reserved before them, break ties at one instant as if they had been entered then."""
    order: list[str] = []
    s = Scheduler(SimClock())
    s.at(100, order.append, "before")
    mark = s.reserve_order(4)
    s.at(100, order.append, "after")  # entered later, but outside the reserved places
    with s.inserting_as_of(mark, 4):
        s.at(100, order.append, "reserved-1")
        s.at(100, order.append, "reserved-2")
    s.at(100, order.append, "last")
    s.run_until(200)
    assert order == ["before", "reserved-1", "reserved-2", "after", "last"]
    # More events than places reserved is an error, not a silent reordering.
    mark = s.reserve_order(1)
    with pytest.raises(RuntimeError, match="2 events entered in 1 reserved places"):
        with s.inserting_as_of(mark, 1):
            s.at(300, order.append, "x")
            s.at(300, order.append, "y")
