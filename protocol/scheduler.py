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

A computer declares its tasks as data — a list of `TaskSpec` (name, period or trigger, phase,
time budget, priority, its clock), as AP_Scheduler's table does — and `add_table` enters them.
Every release is booked by `_release` (on SimClock by its reduced form `_release_sim`, and the
physics step's inline copy of it): it counts an **overrun** when the release ran longer than
its budget (end − start, session µs; never on SimClock, where a release takes no session time)
and, apart from that, a **missed deadline** when it started at or after the following one
(released a whole period late).

The physics step (the one `batch` task) runs on demand on either clock: its releases are not
queued but run whenever the next one comes before the queue's next event, in the queue's
order (on SimClock exactly; on a wall clock just before each event, `_run_until_wall`).
"""

from __future__ import annotations

import heapq
import time
from array import array
from bisect import bisect_left
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from protocol.clock import Clock, ClockView
from protocol.stats import IntHistogram, LineFit, encode_log_bins

# Priorities for events at the same instant (lower runs first).
PRIO_PHYSICS = 0
PRIO_DELIVERY = 10
PRIO_SENSOR = 20
PRIO_CONTROL = 30
# The camera exposure snapshots the plant (already integrated to its instant whatever the
# priority) and costs the emulator more than an MCU task; on the aircraft it is separate
# hardware, so at a shared instant it goes after the sensors and loops it would hold up.
PRIO_CAMERA = 35
PRIO_LOG = 40


@dataclass(frozen=True)
class TaskSpec:
    """One row of a computer's task table (AP_Scheduler-style), entered by `Scheduler.add`.

    `period_us` None: a triggered task, released by `Scheduler.trigger` (a data-ready event,
    e.g. a position fix), fn(now_us, payload); else periodic, released at phase + k·period of
    `view`'s local clock, fn(now_us). `budget_us`: the session time a release may take before
    it counts as an overrun (None: no budget). `computer`: whose task it is (reports, docs).
    `batch`: the plant's fixed step (runs on demand on a wall clock, see `Scheduler`).
    """

    name: str
    fn: Callable[..., Any]
    period_us: int | None = None
    phase_us: int = 0
    budget_us: int | None = None
    priority: int = PRIO_CONTROL
    view: ClockView | None = None
    computer: str = ""
    record: bool = True
    batch: bool = False

    @property
    def triggered(self) -> bool:
        return self.period_us is None

    def rate_hz(self) -> float | None:
        """Nominal release rate (None for a triggered task)."""
        return None if self.period_us is None else 1e6 / self.period_us


#: Release records kept raw per task: at most 2 × this many, and beyond the last
#: RECORDS_KEEP_US of session time the oldest are folded into statistics.
RECORDS_KEEP = 32_768
RECORDS_KEEP_US = 120_000_000
#: How many new releases between two checks of whether to fold.
FOLD_CHECK_EVERY = 1024


@dataclass
class FoldedReleases:
    """Statistics of the releases folded out of a task's raw records (see `protocol.stats`)."""

    starts: LineFit = field(default_factory=LineFit)  # start µs against release index
    error_us: IntHistogram = field(default_factory=IntHistogram)  # |start − planned|
    cpu_bins: IntHistogram = field(default_factory=IntHistogram)  # encode_log_bins(cpu ns)
    cpu_ns_total: int = 0
    cpu_ns_max: int = 0
    first_start: int = 0


@dataclass
class ReleaseRecords:
    """Per-release timing of one task: planned, start and end (session µs), host CPU ns.

    The arrays hold every release of the last `keep_us` of session time (and at most
    2 × `keep` releases); older ones are folded into `folded` — exact release-error histogram,
    exact least-squares rate, CPU time in 0.1 % bins (mean and max exact) — so a long
    session's memory stays bounded. Sessions of up to 2 minutes (and 2 × `keep` releases per
    task) keep everything raw. `len()` counts every release.
    """

    planned: array = field(default_factory=lambda: array("q"))
    start: array = field(default_factory=lambda: array("q"))
    end: array = field(default_factory=lambda: array("q"))
    cpu_ns: array = field(default_factory=lambda: array("q"))
    keep: int = RECORDS_KEEP
    keep_us: int = RECORDS_KEEP_US
    check_at: int = FOLD_CHECK_EVERY  # raw length at which `maybe_fold` looks next
    folded: FoldedReleases | None = None
    folded_n: int = 0

    def __len__(self) -> int:
        return self.folded_n + len(self.planned)

    def add(self, planned: int, start: int, end: int, cpu_ns: int) -> None:
        """Record one release (folding the oldest when due)."""
        self.planned.append(planned)
        self.start.append(start)
        self.end.append(end)
        self.cpu_ns.append(cpu_ns)
        if len(self.planned) >= self.check_at:
            self.maybe_fold()

    def maybe_fold(self) -> None:
        """Fold what is older than `keep_us` before the newest release, or beyond 2 × `keep`.

        Called by the scheduler when the raw arrays reach `check_at` entries (so it costs one
        comparison per release), and whenever they reach 2 × `keep`.
        """
        n = len(self.start)
        if n:
            newest = self.start[-1]
            cut = bisect_left(self.start, newest - self.keep_us)
            if n >= 2 * self.keep:
                cut = max(cut, n - self.keep)
            if cut:
                self.fold(cut)
        self.check_at = len(self.start) + FOLD_CHECK_EVERY

    def fold(self, count: int) -> None:
        """Fold the oldest `count` raw releases into `folded`."""
        import numpy as np

        planned = np.frombuffer(self.planned, dtype=np.int64)[:count]
        start = np.frombuffer(self.start, dtype=np.int64)[:count]
        cpu = np.frombuffer(self.cpu_ns, dtype=np.int64)[:count]
        f = self.folded
        if f is None:
            f = self.folded = FoldedReleases(first_start=int(start[0]))
        f.starts.add(start)
        f.error_us.add(np.abs(start - planned))
        f.cpu_bins.add(encode_log_bins(cpu))
        f.cpu_ns_total += int(cpu.sum())
        f.cpu_ns_max = max(f.cpu_ns_max, int(cpu.max()))
        del planned, start, cpu
        for a in (self.planned, self.start, self.end, self.cpu_ns):
            del a[:count]
        self.folded_n += count

    def first_start(self) -> int | None:
        """Start of the very first release (folded or raw)."""
        if self.folded is not None:
            return self.folded.first_start
        return self.start[0] if self.start else None


class Task:
    """A schedulable unit of firmware or simulation work (a `TaskSpec` entered)."""

    def __init__(self, name: str, fn: Callable[[int], Any], period_us: int | None,
                 phase_us: int, budget_us: int | None, view: ClockView, priority: int,
                 record: bool, batch: bool = False, computer: str = "") -> None:
        if period_us is not None and period_us <= 0:
            raise ValueError(f"task {name!r}: period must be > 0 µs")
        if budget_us is not None and budget_us <= 0:
            raise ValueError(f"task {name!r}: budget must be > 0 µs")
        self.name = name
        self.fn = fn
        self.period_us = period_us
        self.phase_us = phase_us
        self.budget_us = budget_us
        self.view = view
        self.priority = priority
        self.computer = computer
        self.records = ReleaseRecords() if record else None
        self.k = 0  # index of the next periodic release
        self.overruns = 0  # releases that ran longer than the budget
        self.missed = 0  # releases started at or after the following deadline
        self.batch = batch  # on SimClock, run consecutive releases without the queue

    def local_deadline(self, k: int) -> int:
        assert self.period_us is not None
        return self.phase_us + k * self.period_us

    def next_deadline_us(self) -> int:
        """Session time of release `k` (the next one)."""
        local = self.phase_us + self.k * self.period_us  # type: ignore[operator]
        view = self.view
        return local - view.offset_us if view.drift_ppm == 0.0 else view.session_us(local)


class Scheduler:
    """Time-ordered event queue running periodic tasks, triggered tasks and one-shot events."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.tasks: dict[str, Task] = {}
        self._heap: list[tuple[int, int, int, Any, Any]] = []
        self._seq = 0
        self.simulated = bool(getattr(clock, "is_simulated", False))
        self.stopped = False
        # On a wall clock: io_wait(timeout_s) blocks up to timeout_s for input (e.g. the
        # radio's socket) and handles what arrives — so input is taken the moment it comes
        # instead of by a polling task, and waiting costs no CPU (see _run_until_wall).
        self.io_wait: Callable[[float], None] | None = None
        self._io_polled_us = 0
        # On a wall clock: safe_point(slack_us) runs before each coarse wait with the time left
        # to the next event (e.g. a collection of the youngest GC generation when there is
        # room for it: protocol.realtime_policy.collect_at_safe_point).
        self.safe_point: Callable[[int], Any] | None = None
        # On a wall clock: every one-shot event's (deadline, start, end, CPU ns), like a task's.
        self.event_records = ReleaseRecords()
        # On a wall clock: each coarse wait in io_wait that came back more than LONG_WAIT_US
        # after its timeout (its planned end, start, return; see _wait_wall).
        self.long_waits = ReleaseRecords()

    # -- building the table ----------------------------------------------------------------
    def add(self, spec: TaskSpec) -> Task:
        """Enter one task-table row. A periodic task's first release is its first deadline
        at or after now; a triggered one waits for `trigger`.

        `batch` (for the physics step): on `SimClock`, releases that come before every other
        queued event run back to back without going through the queue — same order, same
        records, a few µs less per release.
        """
        if spec.name in self.tasks:
            raise ValueError(f"duplicate task name {spec.name!r}")
        periodic = spec.period_us is not None
        task = Task(spec.name, spec.fn, int(spec.period_us) if periodic else None,
                    int(spec.phase_us), spec.budget_us, spec.view or ClockView(),
                    spec.priority, spec.record, spec.batch and periodic, spec.computer)
        self.tasks[spec.name] = task
        if periodic:
            local_now = task.view.local_us(self.clock.now_us())
            if local_now > task.phase_us:
                task.k = -(-(local_now - task.phase_us) // task.period_us)
            self._push(task.next_deadline_us(), task.priority, task, None)
        return task

    def add_table(self, table: list[TaskSpec]) -> dict[str, Task]:
        """Enter a computer's task table, in its order (ties at one instant keep it)."""
        return {spec.name: self.add(spec) for spec in table}

    def add_periodic(self, name: str, period_us: int, fn: Callable[[int], Any], *,
                     phase_us: int = 0, budget_us: int | None = None,
                     view: ClockView | None = None, priority: int = PRIO_CONTROL,
                     record: bool = True, batch: bool = False, computer: str = "") -> Task:
        """`add` of a periodic row, released at phase + k·period of `view`; fn(now_us)."""
        return self.add(TaskSpec(name, fn, int(period_us), phase_us, budget_us, priority, view,
                                 computer, record, batch))

    def add_triggered(self, name: str, fn: Callable[[int, Any], Any], *,
                      budget_us: int | None = None, priority: int = PRIO_CONTROL,
                      record: bool = True, computer: str = "") -> Task:
        """`add` of a triggered row, released by `trigger(task, t, payload)`."""
        return self.add(TaskSpec(name, fn, None, 0, budget_us, priority, None, computer,
                                 record))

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

    def reserve_order(self, n: int) -> int:
        """Reserve the next `n` insertion places (the tie-break among events at one instant
        and priority) for events entered later by `inserting_as_of(mark)`: they then order
        exactly as if entered now. For lockstep's deferred DONE (`firmware_sim.process`)."""
        mark = self._seq
        self._seq += n
        return mark

    @contextmanager
    def inserting_as_of(self, mark: int, n: int) -> Iterator[None]:
        """Events entered inside take the places reserved at `mark` (`reserve_order`)."""
        saved = self._seq
        self._seq = mark
        try:
            yield
        finally:
            used = self._seq - mark
            self._seq = saved
        if used > n:
            raise RuntimeError(f"{used} events entered in {n} reserved places")

    # -- running ---------------------------------------------------------------------------
    def next_time_us(self) -> int | None:
        """Session time of the next queued event, or None if the queue is empty."""
        return self._heap[0][0] if self._heap else None

    def run_until(self, t_end_us: int) -> None:
        """Run every event with time ≤ t_end_us (exclusive of later ones), then set the clock."""
        if not self.simulated:
            self._run_until_wall(t_end_us)
            return
        lazy = self._take_on_demand()
        if len(lazy) != 1:  # none, or several plants (their steps interleave in the queue)
            for entry in lazy:
                self._push(entry[0], entry[2].priority, entry[2], None)
            self._run_until_sim(t_end_us)
            return
        nxt, _, task = lazy[0]
        try:
            nxt = self._run_until_sim_on_demand(t_end_us, task, nxt)
        finally:
            self._push(nxt, task.priority, task, None)

    def _run_until_sim(self, t_end_us: int) -> None:
        """`run_until` on SimClock, every release through the queue (`batch` tasks run back
        to back while they come first, `_run_batch`)."""
        heap = self._heap
        clock = self.clock
        pop = heapq.heappop
        release = self._release_sim
        while heap and heap[0][0] <= t_end_us and not self.stopped:
            t, prio, _, item, payload = pop(heap)
            now = clock.sleep_until(t)
            if type(item) is not Task and not isinstance(item, Task):
                item(*payload)
                continue
            if item.batch:
                self._run_batch(item, t, prio, t_end_us)
                continue
            nxt = release(item, t, now, payload)
            if nxt is not None:
                self._push(nxt, prio, item, None)
        if not self.stopped:
            clock.sleep_until(t_end_us)

    def _run_until_sim_on_demand(self, t_end_us: int, task: Task, nxt: int) -> int:
        """`run_until` on SimClock with the physics step (the one `batch` task) on demand, as
        on a wall clock: its releases are not queued; each runs when it comes before the
        queue's next event — planned earlier, or at the same instant with a lower priority
        number — exactly the order the queue gives (a thousand heap operations less per
        simulated second). Returns its next release (for the queue). The other releases are
        booked by `_release_sim`."""
        heap = self._heap
        clock = self.clock
        pop = heapq.heappop
        push = heapq.heappush
        release = self._release_sim
        perf = time.perf_counter_ns
        fn = task.fn
        prio = task.priority
        period = task.period_us
        view = task.view
        fixed_step = view.drift_ppm == 0.0  # consecutive releases exactly `period` apart
        rec = task.records
        if rec is not None:
            a_planned, a_start = rec.planned.append, rec.start.append
            a_end, a_cpu = rec.end.append, rec.cpu_ns.append
            planned_arr = rec.planned
        while not self.stopped:
            if heap:
                h = heap[0]
                ht = h[0]
                if nxt < ht or (nxt == ht and prio < h[1]):
                    if nxt > t_end_us:
                        break
                elif ht > t_end_us:
                    break
                else:
                    # The queue's next event.
                    t, hprio, _, item, payload = pop(heap)
                    now = clock.sleep_until(t)
                    if type(item) is not Task and not isinstance(item, Task):
                        item(*payload)
                        continue
                    r = release(item, t, now, payload)
                    if r is not None:
                        self._seq += 1
                        push(heap, (r, hprio, self._seq, item, None))
                    continue
            elif nxt > t_end_us:
                break
            # One physics step, booked as `_release_sim` would (start == end == planned).
            clock.sleep_until(nxt)
            c0 = perf()
            fn(nxt)
            c1 = perf()
            task.k += 1
            if rec is not None:
                a_planned(nxt)
                a_start(nxt)
                a_end(nxt)
                a_cpu(c1 - c0)
                if len(planned_arr) >= rec.check_at:
                    rec.maybe_fold()
            nxt = nxt + period if fixed_step else task.next_deadline_us()
        if not self.stopped:
            clock.sleep_until(t_end_us)
        return nxt

    def _release_sim(self, task: Task, planned: int, now: int, payload: Any = None
                     ) -> int | None:
        """`_release` on SimClock, where a release takes no session time (end == start):
        it can never overrun its budget, so only the record and a missed deadline are
        booked. Returns the next deadline of a periodic task (None: triggered)."""
        c0 = time.perf_counter_ns()
        if task.period_us is None:
            task.fn(now, payload)
            c1 = time.perf_counter_ns()
            nxt = None
        else:
            task.fn(now)
            c1 = time.perf_counter_ns()
            task.k += 1
            nxt = task.next_deadline_us()
            if now >= nxt:
                task.missed += 1
        rec = task.records
        if rec is not None:
            rec.add(planned, now, now, c1 - c0)
        return nxt

    def _release(self, task: Task, planned: int, now: int, payload: Any = None,
                 on_demand: bool = False) -> int | None:
        """Run one release of `task` planned at `planned` and started at `now`, and book it:
        its record, an overrun (over budget), a missed deadline (started at or after the
        following one). Returns the next deadline of a periodic task (None: triggered).

        The one place a release is booked, for every clock and path. `on_demand`: the plant's
        step on a wall clock — it integrates to its planned instant (fn(planned)) and, run
        just before whatever observes it, misses no deadline.
        """
        c0 = time.perf_counter_ns()
        if task.period_us is None:
            task.fn(now, payload)
        else:
            task.fn(planned if on_demand else now)
        c1 = time.perf_counter_ns()
        end = now if self.simulated else self.clock.now_us()
        nxt = None
        if task.period_us is not None:
            task.k += 1
            nxt = task.next_deadline_us()
            if now >= nxt and not on_demand:
                task.missed += 1
        if task.budget_us is not None and end - now > task.budget_us:
            task.overruns += 1
        rec = task.records
        if rec is not None:
            rec.add(planned, now, end, c1 - c0)
        return nxt

    def _run_batch(self, task: Task, t: int, prio: int, t_end_us: int) -> None:
        """A `batch` periodic task on SimClock, released at `t` (already popped).

        Releases run back to back while the next one comes before every queued event (or at
        the same time with a lower priority number) and no later than `t_end_us`; then the
        next release goes back on the queue. The same order, checks and records as one
        release at a time through the queue (on SimClock start == end == planned).
        """
        heap = self._heap
        clock = self.clock
        release = self._release
        while True:
            nxt = release(task, t, clock.sleep_until(t))
            if nxt > t_end_us or self.stopped:  # type: ignore[operator]
                break
            if heap:
                h = heap[0]
                if nxt > h[0] or (nxt == h[0] and prio >= h[1]):  # type: ignore[operator]
                    break
            t = nxt  # type: ignore[assignment]
        self._push(nxt, prio, task, None)

    # -- running on a wall clock -------------------------------------------------------------
    def _run_until_wall(self, t_end_us: int) -> None:
        """`run_until` on a wall clock: each event waits for its deadline, except the
        *on-demand* tasks (`batch`, i.e. the physics step).

        The plant is the simulated world, not a computer: nothing observes it between
        events, so its fixed steps need no wall-clock deadlines of their own. They are run
        just before each event, every step planned before it (or at the same instant with
        a lower priority number), so every observation finds the plant integrated exactly to
        its time, in the same order as on SimClock — and the 1 kHz step costs no waiting or
        spinning. Their records' start is when they really ran (the world's catch-up lag),
        and they count no missed deadlines.

        Waiting: until `spin_us` before a deadline in `io_wait` (or `time.sleep`), then a
        spin; input handled in `io_wait` may queue earlier events, so the queue is looked at
        again after every wait.
        """
        heap = self._heap
        clock = self.clock
        lazy = self._take_on_demand()
        try:
            while not self.stopped:
                t_next = heap[0][0] if heap else None
                if t_next is None or t_next > t_end_us:
                    if self._wait_wall(t_end_us, lazy, PRIO_LOG + 1):
                        break
                    continue
                if not self._wait_wall(t_next, lazy, heap[0][1]):
                    continue
                t, prio, _, item, payload = heapq.heappop(heap)
                if lazy:
                    self._catch_up(lazy, t, prio)  # an event queued during the spin
                self._execute_wall(t, prio, item, payload)
                if self.io_wait is not None and heap:
                    # Input normally waits for the next coarse wait; only a long run of
                    # events closer than the spin apart polls it here — and never just
                    # before a deadline, which the handling would delay.
                    now = clock.now_us()
                    if (now - self._io_polled_us >= self.MAX_COARSE_WAIT_US
                            and heap[0][0] - now > getattr(clock, "spin_us", 0) // 2):
                        self._io_polled_us = now
                        self.io_wait(0.0)
            if lazy and not self.stopped:
                self._catch_up(lazy, t_end_us, PRIO_LOG + 1)
        finally:
            for entry in lazy:
                self._push(entry[0], entry[2].priority, entry[2], None)

    def _take_on_demand(self) -> list[list[Any]]:
        """Remove the on-demand (`batch`) tasks' releases from the queue:
        [[next session µs, local deadline index, task], …]."""
        keep, lazy = [], []
        for entry in self._heap:
            item = entry[3]
            if isinstance(item, Task) and item.batch and item.period_us is not None:
                lazy.append([entry[0], item.k, item])
            else:
                keep.append(entry)
        if lazy:
            self._heap[:] = keep
            heapq.heapify(self._heap)
        return lazy

    #: Longest single coarse wait (µs): on-demand tasks catch up to the present between
    #: waits, so the backlog left to run just before a deadline stays a step or two.
    MAX_COARSE_WAIT_US = 2000
    #: A coarse wait in `io_wait` that returns this much (µs) after its timeout is recorded
    #: in `long_waits` (the release timelines' "input handling").
    LONG_WAIT_US = 100

    def _wait_wall(self, t_us: int, lazy: list[list[Any]], prio: int) -> bool:
        """Wait towards session time `t_us` (an event of priority `prio`): True once it is
        reached (after the final spin); False after a coarse wait (in `io_wait` or a sleep),
        so that the caller looks at the queue again.

        On-demand releases run up to the present before each coarse wait (input taken
        during the wait only queues events after the present) and up to the event itself
        just before the spin (no input is taken during the spin), so the event starts on
        time with the plant already integrated to it."""
        clock = self.clock
        now = clock.now_us()
        gap = t_us - now
        spin = getattr(clock, "spin_us", 0)
        if gap > spin:
            if lazy:
                self._catch_up(lazy, now, PRIO_PHYSICS)
                now = clock.now_us()
                gap = t_us - now
                if gap <= spin:
                    return False
            if self.safe_point is not None and self.safe_point(gap):
                return False  # it took time: look at the clock and the queue again
            timeout = min(gap - spin, self.MAX_COARSE_WAIT_US) / 1e6
            if self.io_wait is not None:
                self._io_polled_us = now
                self.io_wait(timeout)
                back = clock.now_us()
                if back - now > timeout * 1e6 + self.LONG_WAIT_US:
                    # Came back later than asked: input handling that ran long, or a
                    # handler that blocked — what a late release then waited for.
                    self.long_waits.add(now + int(timeout * 1e6), now, back, 0)
            else:
                time.sleep(timeout)
            return False
        if lazy:
            self._catch_up(lazy, t_us, prio)
        if gap > 0:
            clock.sleep_until(t_us)  # the spin
        return True

    def _catch_up(self, lazy: list[list[Any]], t_us: int, prio: int) -> None:
        """Run every on-demand release planned before (t_us, prio)."""
        clock = self.clock
        for entry in lazy:
            nxt, _, task = entry
            while nxt < t_us or (nxt == t_us and task.priority <= prio):
                nxt = self._release(task, nxt, clock.now_us(), on_demand=True)
            entry[0] = nxt

    def _execute_wall(self, t: int, prio: int, item: Any, payload: Any) -> None:
        """One queued event on a wall clock (a release is booked by `_release`; a one-shot
        event — a wire's delivery — in `event_records`, so that the release timelines show
        what held a late release up)."""
        if not isinstance(item, Task):
            clock = self.clock
            start = clock.now_us()
            c0 = time.perf_counter_ns()
            item(*payload)
            self.event_records.add(t, start, clock.now_us(), time.perf_counter_ns() - c0)
            return
        nxt = self._release(item, t, self.clock.now_us(), payload)
        if nxt is not None:
            self._push(nxt, prio, item, None)

    def stop(self) -> None:
        """Stop `run_until` after the current event (e.g. a failsafe ends the session)."""
        self.stopped = True

    def achieved_rate_hz(self, name: str) -> float:
        """Mean release rate of a task from its records: (n − 1) / (last − first start)."""
        rec = self.tasks[name].records
        if rec is None or len(rec) < 2:
            return 0.0
        span = rec.start[-1] - rec.first_start()  # type: ignore[operator]
        return (len(rec) - 1) * 1e6 / span if span > 0 else 0.0
