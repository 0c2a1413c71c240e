"""The real-time policy of a session's processes: who gets the CPU first on the host.

On the aircraft MCU1 and MCU2 are processors of their own; in the emulator their programs
are host processes that share the cores with the camera render, the ground station and
whatever else the host runs. In `realtime` sessions a process of a *timed* role (one that
releases MCU or sensor tasks on a wall clock: the vehicle process of the `vehicle_process`
topology, or the plant, MCU1 and MCU2 processes of the `per_computer` one) asks the kernel
for `SCHED_FIFO` at `[realtime] priority` — it then preempts every normal process the moment
its deadline's sleep ends, instead of waiting for the fair scheduler to give it a slice —
and is optionally pinned to `[realtime] cpus`. The render and the ground station stay
normal processes, at `render_nice` / `ground_station_nice`, below every FIFO process.

A FIFO process must never spin with nothing to do: the scheduler's spin before a deadline is
`spin_us` long (shorter under FIFO, whose wake-up from a sleep is prompt: see
docs/timing.md), the coarse waits block in the kernel, and the kernel's RT throttling
(`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) still leaves every core's last
5 % to normal processes. The policy is set with `SCHED_RESET_ON_FORK`, so a child a timed
process starts (the camera process) begins as a normal process.

The cyclic garbage collector: with `gc = "freeze"` everything built before the session
starts is moved out of the collector's sight (`gc.freeze()`), so its passes stay short; with
`"manual"` the automatic collector is also switched off in the timed process and the
scheduler collects the youngest generation only when the next deadline is far
(`collect_at_safe_point`). `GcMonitor` records every pass (for the release timelines).

Where the host refuses (not root, no CAP_SYS_NICE, a container's seccomp, a CPU not in the
process's set) or has a single CPU for the session, it goes on as a normal one and
`apply_realtime_policy` returns a warning saying what was refused; the caller logs it and
records it in timing.json.
"""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

#: Roles whose tasks are released on a wall clock (MCU programs, sensors): SCHED_FIFO.
TIMED_ROLES = ("vehicle", "plant", "mcu1", "mcu2")
#: The roles that start the session's idle pollers (one set per session: the process that
#: owns the simulated world).
IDLE_POLL_ROLES = ("vehicle", "plant")
#: Roles that run below them.
BACKGROUND_ROLES = ("render", "ground_station")
ROLES = TIMED_ROLES + BACKGROUND_ROLES
SCHEDULERS = ("fifo", "normal")
GC_MODES = ("freeze", "manual", "default")
#: The spin before a deadline when no spin_us is configured (µs): under SCHED_FIFO the sleep
#: ends within ~60 µs at p99 on a loaded 2-core VM; a normal process may be woken ms late,
#: which only a longer spin (holding the core) hides.
DEFAULT_SPIN_FIFO_US = 200
DEFAULT_SPIN_NORMAL_US = 1000


@dataclass(frozen=True)
class RealtimeParams:
    """The `[realtime]` section: how realtime sessions' processes are scheduled on the host.

    scheduler            "fifo": the timed roles ask for SCHED_FIFO; "normal": they stay
                         SCHED_OTHER (today's behaviour before the policy)
    priority             SCHED_FIFO priority of the timed roles (2–99; MCU2 one below it
                         in the per-computer topology: its lateral loop is the long release
                         with the looser deadline)
    cpus                 CPUs the timed roles are pinned to ([] : not pinned)
    render_nice          niceness of the camera process (0–19)
    ground_station_nice  niceness of the ground station (0–19)
    spin_us              the scheduler's spin before a deadline (µs; unset: 200 under FIFO,
                         1000 otherwise)
    gc                   "freeze" (start-up objects frozen), "manual" (and automatic
                         collection off, the youngest generation collected at safe points),
                         "default" (Python's own)
    idle_poll            keep the session's CPUs from halting when idle (a SCHED_IDLE
                         spinner per CPU, `protocol.idle_poll`), started by the vehicle or
                         plant process when it got SCHED_FIFO: on a VM a halted vCPU wakes
                         a sleeping FIFO process ~ms late
    """

    scheduler: str = "fifo"
    priority: int = 50
    cpus: tuple[int, ...] = ()
    render_nice: int = 5
    ground_station_nice: int = 0
    spin_us: int | None = None
    gc: str = "freeze"
    idle_poll: bool = True

    def __post_init__(self) -> None:
        if self.scheduler not in SCHEDULERS:
            raise ValueError(f"scheduler must be one of {SCHEDULERS}, not {self.scheduler!r}")
        if not 2 <= self.priority <= 99:
            raise ValueError(f"priority must be in [2, 99] (SCHED_FIFO; MCU2 "
                             f"takes priority − 1), not {self.priority}")
        if any(c < 0 for c in self.cpus) or len(set(self.cpus)) != len(self.cpus):
            raise ValueError(f"cpus must be distinct CPU numbers ≥ 0, not {list(self.cpus)}")
        for name in ("render_nice", "ground_station_nice"):
            if not 0 <= getattr(self, name) <= 19:
                raise ValueError(f"{name} must be in [0, 19], not {getattr(self, name)}")
        if self.spin_us is not None and not 0 <= self.spin_us <= 10_000:
            raise ValueError(f"spin_us must be in [0, 10000] µs, not {self.spin_us}")
        if self.gc not in GC_MODES:
            raise ValueError(f"gc must be one of {GC_MODES}, not {self.gc!r}")

    def spin_for(self, fifo: bool) -> int:
        """The scheduler's spin (µs) for a process that does (not) run under SCHED_FIFO."""
        if self.spin_us is not None:
            return self.spin_us
        return DEFAULT_SPIN_FIFO_US if fifo else DEFAULT_SPIN_NORMAL_US


@dataclass
class AppliedPolicy:
    """What a process got (timing.json `per_computer.*.process`): role, scheduler, priority,
    CPUs, niceness, GC mode, the spin, and every refusal as a warning."""

    role: str
    scheduler: str = "normal"
    priority: int = 0
    cpus: list[int] = field(default_factory=list)
    nice: int = 0
    gc: str = "default"
    spin_us: int = DEFAULT_SPIN_NORMAL_US
    warnings: list[str] = field(default_factory=list)
    pid: int = 0
    idle_poll_cpus: list[int] = field(default_factory=list)

    @property
    def fifo(self) -> bool:
        return self.scheduler == "fifo"

    def as_dict(self) -> dict[str, Any]:
        return {"role": self.role, "pid": self.pid, "scheduler": self.scheduler,
                "priority": self.priority, "cpus": self.cpus, "nice": self.nice,
                "gc": self.gc, "spin_us": self.spin_us, "idle_poll": self.idle_poll_cpus,
                "warnings": list(self.warnings)}


def role_priority(role: str, params: RealtimeParams) -> int:
    """SCHED_FIFO priority of a timed role: MCU1, the plant (its IMU) and the one-process
    vehicle at `priority` — their tasks are short and their deadlines the tightest (p99
    ≤ 50 µs) — MCU2 one below: its lateral loop is the long release (~1 ms) with the looser
    target (≤ 200 µs), and on a 2-core host the kernel then preempts it, not them, when
    both cores are busy."""
    return params.priority - 1 if role == "mcu2" else params.priority


def apply_realtime_policy(role: str, params: RealtimeParams, *,
                          setscheduler: Callable[..., None] | None = None,
                          setaffinity: Callable[..., None] | None = None,
                          nice: Callable[[int], int] | None = None,
                          cpus_available: Callable[[], int] | None = None) -> AppliedPolicy:
    """Apply `params` to the calling process as `role` (one of `ROLES`); never raises for a
    refusal — the process then goes on as a normal one and the refusal is in `warnings`.

    Call it once per process, after start-up (its children are started: the policy resets
    on fork anyway) and before the timed loop. The GC part (`gc.freeze`, for "manual" also
    `gc.disable`) applies to timed roles only. The `setscheduler`, `setaffinity`, `nice`
    hooks stand in for `os.sched_setscheduler`, `os.sched_setaffinity`, `os.nice`, and
    `cpus_available` for the number of CPUs the process may run on before pinning (tests).
    With one CPU the process stays normal (a warning): a FIFO process there would hold the only core
    whenever it runs or spins, ahead of the render and the station it exchanges data with.
    """
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, not {role!r}")
    setscheduler = setscheduler or getattr(os, "sched_setscheduler", None)
    setaffinity = setaffinity or getattr(os, "sched_setaffinity", None)
    nice = nice or os.nice
    out = AppliedPolicy(role=role, pid=os.getpid())
    if role in BACKGROUND_ROLES:
        want = params.render_nice if role == "render" else params.ground_station_nice
        try:
            out.nice = nice(0)
            if want > out.nice:
                out.nice = nice(want - out.nice)
        except OSError as e:
            out.warnings.append(f"{role}: nice {want} refused ({e.strerror or e}); "
                                "it runs at the niceness it had")
        out.spin_us = params.spin_for(False)
        return out
    if cpus_available is None:
        def cpus_available() -> int:
            return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
                else (os.cpu_count() or 1)
    n_cpus = cpus_available()  # before pinning: the CPUs the session's processes share
    if params.cpus:
        try:
            if setaffinity is None:
                raise OSError("os.sched_setaffinity is not available on this host")
            setaffinity(0, set(params.cpus))
            out.cpus = sorted(params.cpus)
        except OSError as e:
            out.warnings.append(f"{role}: pinning to CPUs {list(params.cpus)} refused "
                                f"({getattr(e, 'strerror', None) or e}); not pinned")
    if params.scheduler == "fifo" and n_cpus < 2:
        out.warnings.append(f"{role}: SCHED_FIFO not asked for: this process may run on "
                            f"{n_cpus} CPU only (a FIFO process would hold it ahead of the "
                            "render and the station); running as a normal process")
    elif params.scheduler == "fifo":
        prio = role_priority(role, params)
        try:
            if setscheduler is None:
                raise OSError("os.sched_setscheduler is not available on this host")
            flags = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
            setscheduler(0, flags, os.sched_param(prio))
            out.scheduler, out.priority = "fifo", prio
        except (OSError, AttributeError) as e:
            why = getattr(e, "strerror", None) or e
            out.warnings.append(f"{role}: SCHED_FIFO priority {prio} refused ({why}: needs "
                                "root or CAP_SYS_NICE, and an RT budget in a container); "
                                "running as a normal process")
    out.spin_us = params.spin_for(out.fifo)
    if params.gc in ("freeze", "manual"):
        gc.collect()
        gc.freeze()
        if params.gc == "manual":
            gc.disable()
    out.gc = params.gc
    return out


#: A safe point collects the youngest generation only with at least this long (µs) until
#: the next deadline (a gen-0 pass of the session's few new objects costs ~0.1–1 ms).
SAFE_POINT_SLACK_US = 4000


def collect_at_safe_point(slack_us: int) -> bool:
    """`gc = "manual"`: collect generation 0 (1 every 10th time, as Python's thresholds
    would) if it is due and `slack_us` to the next deadline is enough; True if it ran."""
    if gc.isenabled() or slack_us < SAFE_POINT_SLACK_US:
        return False
    t0, t1, _ = gc.get_threshold()
    c0, c1, _ = gc.get_count()
    if c0 < t0:
        return False
    gc.collect(1 if c1 + 1 >= t1 else 0)
    return True


class GcMonitor:
    """Every cyclic-GC pass of this process: (start, end) on the host's monotonic clock (µs)
    and its generation — to tell a release delayed by a collection from one delayed by the
    OS (docs/timing.md, the release timelines)."""

    def __init__(self) -> None:
        self.passes: list[tuple[int, int, int]] = []
        self._start = 0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict[str, int]) -> None:
        now = time.monotonic_ns() // 1000
        if phase == "start":
            self._start = now
        else:
            self.passes.append((self._start, now, int(info.get("generation", 0))))

    def close(self) -> None:
        if self._callback in gc.callbacks:
            gc.callbacks.remove(self._callback)

    def summary(self) -> dict[str, Any]:
        """n, total and max pause (µs), per generation counts."""
        d = [e - s for s, e, _ in self.passes]
        gens = [g for _, _, g in self.passes]
        return {"passes": len(d), "total_us": int(sum(d)), "max_us": int(max(d, default=0)),
                "by_generation": [gens.count(g) for g in range(3)]}


def context_switches() -> dict[str, int]:
    """This process's voluntary and involuntary context switches so far (getrusage)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return {"voluntary": int(r.ru_nvcsw), "involuntary": int(r.ru_nivcsw)}


class TimedProcess:
    """A timed process's real-time policy for one session, start to report — what each
    process of a realtime session does with `[realtime]` (the vehicle process today; the
    plant, MCU1 and MCU2 processes of the per-computer topology):

        tp = TimedProcess("mcu1", cfg.realtime, log_name="mcu1")
        tp.start(sched, clock)          # after start-up, before the timed loop
        ...                             # the session
        timing["per_computer"] = per_computer_timing(sched, tasks, tp.process_block())
        samples.update(tp.samples(clock.epoch_monotonic_us))

    `start` applies the policy (each refusal printed as ``<log_name>: WARNING: …`` on
    stderr), sets the clock's spin, hooks the GC safe point into the scheduler (`gc =
    "manual"`) and starts counting context switches and GC passes."""

    def __init__(self, role: str, params: RealtimeParams, log_name: str = "") -> None:
        if role not in TIMED_ROLES:
            raise ValueError(f"role must be one of {TIMED_ROLES}, not {role!r}")
        self.role = role
        self.params = params
        self.log_name = log_name or role
        self.policy: AppliedPolicy | None = None
        self.gc_monitor: GcMonitor | None = None
        self._csw0: dict[str, int] = {}
        self._sched: Any = None
        self.pollers: Any = None  # protocol.idle_poll.IdlePollers, when started

    def start(self, sched: Any, clock: Any, **hooks: Any) -> AppliedPolicy:
        """Apply the policy to this process and hook it into `sched` and `clock` (a
        WallClock: its `spin_us`); `hooks`: `apply_realtime_policy`'s stand-ins and
        `idle_pollers` (the `IdlePollers` class's: tests).

        A vehicle or plant process that got SCHED_FIFO starts the session's idle pollers
        (`idle_poll`) on the CPUs the timed processes use: its pinned set, else every CPU
        it may run on."""
        import sys

        from protocol.idle_poll import IdlePollers

        start_pollers = hooks.pop("idle_pollers", IdlePollers)
        got = self.policy = apply_realtime_policy(self.role, self.params, **hooks)
        if self.params.idle_poll and got.fifo and self.role in IDLE_POLL_ROLES:
            cpus = got.cpus or sorted(os.sched_getaffinity(0))
            self.pollers = start_pollers(cpus)
            got.idle_poll_cpus = list(self.pollers.cpus)
            got.warnings.extend(self.pollers.warnings)
        for w in got.warnings:
            print(f"{self.log_name}: WARNING: {w}", file=sys.stderr, flush=True)
        clock.spin_us = got.spin_us
        if self.params.gc == "manual":
            sched.safe_point = collect_at_safe_point
        self._sched = sched
        self.gc_monitor = GcMonitor()
        self._csw0 = context_switches()
        print(f"{self.log_name}: realtime policy {got.scheduler}"
              f"{f' priority {got.priority}' if got.fifo else ''}, cpus {got.cpus or 'any'}, "
              f"gc {got.gc}, spin {got.spin_us} µs"
              f"{f', idle pollers on CPUs {got.idle_poll_cpus}' if got.idle_poll_cpus else ''}",
              file=sys.stderr, flush=True)
        return got

    def stop(self) -> None:
        """The session's timed loop is over: end the idle pollers this process started."""
        if self.pollers is not None:
            self.pollers.stop()

    def process_block(self) -> dict[str, Any] | None:
        """timing.json's `per_computer.*.process`: the policy got, the context switches and
        GC passes since `start` (None before it: e.g. a lockstep session)."""
        if self.policy is None:
            return None
        out = self.policy.as_dict()
        csw = context_switches()
        out["context_switches"] = {k: csw[k] - self._csw0[k] for k in csw}
        out["gc_passes"] = self.gc_monitor.summary() if self.gc_monitor else None
        return out

    def samples(self, epoch_monotonic_us: int) -> dict[str, Any]:
        """timing_samples.npz `gc_passes_us` (each GC pass: start, end session µs,
        generation), `events_us` (each one-shot event — a wire's delivery — planned, start,
        end) and `long_waits_us` (each coarse wait whose input handling came back more than
        `Scheduler.LONG_WAIT_US` late: planned end, start, return): with
        `releases_us/<task>`, what held a late release up. Stops the GC monitor."""
        import numpy as np

        if self.gc_monitor is None:
            return {}
        self.gc_monitor.close()
        a = np.asarray(self.gc_monitor.passes, dtype=np.int64).reshape(-1, 3)
        a[:, :2] -= epoch_monotonic_us
        def rows(rec: Any) -> Any:
            return np.stack([np.frombuffer(x, dtype=np.int64)
                             for x in (rec.planned, rec.start, rec.end)], axis=1)

        return {"gc_passes_us": a, "events_us": rows(self._sched.event_records),
                "long_waits_us": rows(self._sched.long_waits)}
