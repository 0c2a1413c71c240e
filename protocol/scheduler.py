"""A task-table rate scheduler with absolute deadlines, in the manner of ArduPilot's AP_Scheduler.

Each periodic task is (name, period, phase, time budget, callable), released at
phase + k·period of *its computer's* clock (a `ClockView` with offset and drift), never by
"sleep(period)", so rates cannot drift. Triggered tasks (a loop released by a data-ready event,
e.g. MCU2's lateral loop on each position measurement) and one-shot events (a wire delivering
a message) share the same time-ordered queue. Every release is recorded — planned time, start,
end — and these records, not ad-hoc prints, feed the timing report.

On `SimClock` the clock jumps from event to event (start == planned by construction); on
`WallClock` the scheduler waits for each deadline and records how late it really started.
Ties at one instant run in (priority, insertion) order, so the physics step to t happens
before sensors sample at t and before controllers use them.
"""

from __future__ import annotations

import heapq
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from protocol.clock import Clock, ClockView

# Priorities for events at the same instant (lower runs first).
PRIO_PHYSICS = 0
PRIO_DELIVERY = 10
PRIO_SENSOR = 20
PRIO_CONTROL = 30
PRIO_LOG = 40


@dataclass
class ReleaseRecords:
    """Per-release timing of one task: planned, start and end (session µs), host CPU µs."""

    planned: array = field(default_factory=lambda: array("q"))
    start: array = field(default_factory=lambda: array("q"))
    end: array = field(default_factory=lambda: array("q"))
    cpu_ns: array = field(default_factory=lambda: array("q"))

    def __len__(self) -> int:
        return len(self.planned)


class Task:
    """A schedulable unit of firmware or simulation work."""

    def __init__(self, name: str, fn: Callable[[int], Any], period_us: int | None,
                 phase_us: int, budget_us: int | None, view: ClockView, priority: int,
                 record: bool, batch: bool = False) -> None:
        if period_us is not None and period_us <= 0:
            raise ValueError(f"task {name!r}: period must be > 0 µs")
        self.name = name
        self.fn = fn
        self.period_us = period_us
        self.phase_us = phase_us
        self.budget_us = budget_us
        self.view = view
        self.priority = priority
        self.records = ReleaseRecords() if record else None
        self.k = 0  # index of the next periodic release
        self.overruns = 0  # execution past the next release (or past the budget)
        self.missed = 0  # started at or after the following deadline
        self.batch = batch  # on SimClock, run consecutive releases without the queue

    def local_deadline(self, k: int) -> int:
        assert self.period_us is not None
        return self.phase_us + k * self.period_us


class Scheduler:
    """Time-ordered event queue running periodic tasks, triggered tasks and one-shot events."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.tasks: dict[str, Task] = {}
        self._heap: list[tuple[int, int, int, Any, Any]] = []
        self._seq = 0
        self.simulated = bool(getattr(clock, "is_simulated", False))
        self.stopped = False

    # -- building the table ----------------------------------------------------------------
    def add_periodic(self, name: str, period_us: int, fn: Callable[[int], Any], *,
                     phase_us: int = 0, budget_us: int | None = None,
                     view: ClockView | None = None, priority: int = PRIO_CONTROL,
                     record: bool = True, batch: bool = False) -> Task:
        """Add a task released at phase + k·period of `view`'s local clock; fn(now_us).

        `batch` (for the physics step): on `SimClock`, releases that come before every other
        queued event run back to back without going through the queue — same order, same
        records, a few µs less per release.
        """
        if name in self.tasks:
            raise ValueError(f"duplicate task name {name!r}")
        task = Task(name, fn, int(period_us), int(phase_us), budget_us, view or ClockView(),
                    priority, record, batch)
        self.tasks[name] = task
        now = self.clock.now_us()
        # First release: the first deadline at or after now.
        local_now = task.view.local_us(now)
        if local_now > task.phase_us:
            task.k = -(-(local_now - task.phase_us) // task.period_us)
        self._push(task.view.session_us(task.local_deadline(task.k)), task.priority, task, None)
        return task

    def add_triggered(self, name: str, fn: Callable[[int, Any], Any], *,
                      budget_us: int | None = None, priority: int = PRIO_CONTROL,
                      record: bool = True) -> Task:
        """Add a task released by `trigger(name, t, payload)`; fn(now_us, payload)."""
        if name in self.tasks:
            raise ValueError(f"duplicate task name {name!r}")
        task = Task(name, fn, None, 0, budget_us, ClockView(), priority, record)
        self.tasks[name] = task
        return task

    def trigger(self, task: Task, t_us: int, payload: Any = None) -> None:
        """Release a triggered task at session time `t_us` with `payload`."""
        self._seq += 1
        heapq.heappush(self._heap, (int(t_us), task.priority, self._seq, task, payload))

    def at(self, t_us: int, fn: Callable[..., Any], *args: Any,
           priority: int = PRIO_DELIVERY) -> None:
        """Run fn(*args) once at session time `t_us` (e.g. a wire delivering a message)."""
        self._seq += 1
        heapq.heappush(self._heap, (int(t_us), priority, self._seq, fn, args))

    def _push(self, t_us: int, prio: int, item: Any, payload: Any) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (int(t_us), prio, self._seq, item, payload))

    # -- running ---------------------------------------------------------------------------
    def next_time_us(self) -> int | None:
        """Session time of the next queued event, or None if the queue is empty."""
        return self._heap[0][0] if self._heap else None

    def run_until(self, t_end_us: int) -> None:
        """Run every event with time ≤ t_end_us (exclusive of later ones), then set the clock."""
        heap = self._heap
        clock = self.clock
        pop = heapq.heappop
        push = heapq.heappush
        perf = time.perf_counter_ns
        simulated = self.simulated
        while heap and heap[0][0] <= t_end_us and not self.stopped:
            t, prio, _, item, payload = pop(heap)
            now = clock.sleep_until(t)
            if type(item) is not Task and not isinstance(item, Task):
                item(*payload)
                continue
            task = item
            period = task.period_us
            if period is None:  # triggered
                c0 = perf()
                task.fn(now, payload)
                c1 = perf()
                end = now if simulated else clock.now_us()
            elif task.batch and simulated:
                self._run_batch(task, t, prio, t_end_us)
                continue
            else:
                c0 = perf()
                task.fn(now)
                c1 = perf()
                end = now if simulated else clock.now_us()
                task.k += 1
                view = task.view
                local = task.phase_us + task.k * period  # task.local_deadline(task.k)
                nxt = local - view.offset_us if view.drift_ppm == 0.0 else \
                    view.session_us(local)
                if end > nxt:
                    task.overruns += 1
                if now >= nxt:
                    task.missed += 1
                self._seq += 1
                push(heap, (nxt, prio, self._seq, task, None))
            if task.budget_us is not None and (c1 - c0) // 1000 > task.budget_us:
                task.overruns += 1
            rec = task.records
            if rec is not None:
                rec.planned.append(t)
                rec.start.append(now)
                rec.end.append(end)
                rec.cpu_ns.append(c1 - c0)
        if not self.stopped:
            clock.sleep_until(t_end_us)

    def _run_batch(self, task: Task, t: int, prio: int, t_end_us: int) -> None:
        """A `batch` periodic task on SimClock, released at `t` (already popped).

        Releases run back to back while the next one comes before every queued event (or at
        the same time with a lower priority number) and no later than `t_end_us`; then the
        next release goes back on the queue. The same order, checks and records as one
        release at a time through the queue (on SimClock start == end == planned).
        """
        heap = self._heap
        clock = self.clock
        perf = time.perf_counter_ns
        fn = task.fn
        period, phase, budget = task.period_us, task.phase_us, task.budget_us
        view = task.view
        # Local → session time without the call when the view has no drift (exact).
        offset = view.offset_us if view.drift_ppm == 0.0 else None
        session_us = view.session_us
        rec = task.records
        if rec is not None:
            planned, start, end, cpu = (rec.planned.append, rec.start.append, rec.end.append,
                                        rec.cpu_ns.append)
        k = task.k
        while True:
            now = clock.sleep_until(t)
            c0 = perf()
            fn(now)
            c1 = perf()
            k += 1
            task.k = k
            nxt = phase + k * period - offset if offset is not None else \
                session_us(phase + k * period)
            if now > nxt:
                task.overruns += 1
            if now >= nxt:
                task.missed += 1
            if budget is not None and (c1 - c0) // 1000 > budget:
                task.overruns += 1
            if rec is not None:
                planned(t)
                start(now)
                end(now)
                cpu(c1 - c0)
            if nxt > t_end_us or self.stopped:
                break
            if heap:
                h = heap[0]
                if nxt > h[0] or (nxt == h[0] and prio >= h[1]):
                    break
            t = nxt
        self._push(nxt, prio, task, None)

    def stop(self) -> None:
        """Stop `run_until` after the current event (e.g. a failsafe ends the session)."""
        self.stopped = True

    def achieved_rate_hz(self, name: str) -> float:
        """Mean release rate of a task from its records: (n − 1) / (last − first start)."""
        rec = self.tasks[name].records
        if rec is None or len(rec) < 2:
            return 0.0
        span = rec.start[-1] - rec.start[0]
        return (len(rec) - 1) * 1e6 / span if span > 0 else 0.0
