"""Idle pollers: keep a realtime session's CPUs from halting while its timed processes sleep.

A timed process (SCHED_FIFO) sleeps in its coarse wait until `spin_us` before a deadline.
On a virtual machine an idle vCPU halts (the guest's idle loop executes HLT and the vCPU
leaves the physical core), and the timer that ends the sleep must first get the vCPU
scheduled again: on the 2-core Firecracker VM of docs/timing.md a SCHED_FIFO `select(2 ms)`
ended p50 70 µs, p99 773 µs, max 3 ms late with the host idle — and p99 76–99 µs with both
CPUs kept busy. The kernel's own remedies (the cpuidle haltpoll driver, `idle=poll`, a PM
QoS request on `/dev/cpu_dma_latency`) need a kernel setting or a cpuidle driver the VM
may not have (this one has none: the QoS request changes nothing).

A poller is a process pinned to one CPU at `SCHED_IDLE` that spins: the CPU then never goes
idle, and anything that wants it — the FIFO processes, the render, the ground station —
preempts the poller at once (SCHED_IDLE runs only when nothing else is runnable). It costs
the host that CPU's idle time for the session's length, which is why it is a setting
(`[realtime] idle_poll`) and only started for a FIFO session. It dies with the process that
started it (`PR_SET_PDEATHSIG`, and it checks its parent), so a killed session leaves no
poller behind.
"""

from __future__ import annotations

import os
import subprocess
import sys

#: The poller's program: set SCHED_IDLE, pin, die with the parent, spin.
POLLER = r"""
import ctypes, os, signal, sys
cpu, parent = int(sys.argv[1]), int(sys.argv[2])
try:
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
except (OSError, AttributeError):
    pass
os.sched_setaffinity(0, {cpu})
os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
sys.stdout.write("ok\n")
sys.stdout.flush()
while os.getppid() == parent:
    for _ in range(200_000):
        pass
"""


class IdlePollers:
    """One SCHED_IDLE spinning process per CPU in `cpus`, started at once; `stop()` ends
    them. `cpus` are the CPUs that started (a CPU refused is in `warnings`)."""

    def __init__(self, cpus: list[int]) -> None:
        self.cpus: list[int] = []
        self.warnings: list[str] = []
        self._procs: list[subprocess.Popen] = []
        for cpu in cpus:
            p = subprocess.Popen([sys.executable, "-c", POLLER, str(cpu), str(os.getpid())],
                                 stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE)
            ok = p.stdout.readline().strip() == b"ok" if p.stdout else False
            if ok:
                self._procs.append(p)
                self.cpus.append(cpu)
                continue
            p.kill()
            _, err = p.communicate()
            last = (err.decode(errors="replace").strip().splitlines() or ["no reason"])[-1]
            self.warnings.append(f"idle poller on CPU {cpu} refused ({last}); that CPU may "
                                 "halt when idle")

    def stop(self) -> None:
        """End every poller (idempotent)."""
        for p in self._procs:
            if p.poll() is None:
                p.kill()
            p.wait()
            for f in (p.stdout, p.stderr):
                if f is not None:
                    f.close()
        self._procs = []

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self._procs]
