"""One computer of the octorotor as a process of its own (issue 18): what the three share.

Each process builds the whole composition (`firmware_sim.octorotor.Octorotor`) exactly as the
in-process session does — the same seeded streams, the same true airframe, MCU1's ground
alignment — but enters only its own computer's rows of the task table into its scheduler
(`OWNER`) and binds only its own parts. The other computers' objects stay inert: nothing
releases them. Every output that crosses to another computer is redirected onto a real wire
(`protocol.transports`), announced to the coordinator with the key or delivery time the
sender's link model gave it (`protocol.lockstep_sync`); every input is read from its wire
when a grant announces it, and enters the scheduler at that time — so each process runs the
in-process session's events of its computer, in their order.
"""

from __future__ import annotations

import json
import select
import socket
import sys
import time
from pathlib import Path
from typing import Any

from firmware_sim.octorotor import Octorotor
from firmware_sim.parts import bind
from firmware_sim.vehicle_config import VehicleConfig
from protocol.clock import SimClock, WallClock, s_to_us
from protocol.link import Link
from protocol.lockstep_sync import Key, LineReader, Runner, encode
from protocol.scheduler import PRIO_DELIVERY, Scheduler

#: Which process runs a task-table row (`TaskSpec.computer`); the rest is the plant's.
OWNER = {"mcu1": "mcu1", "mcu2": "mcu2"}
#: A wire's message that has not arrived this long after its announcement: a failed peer.
WIRE_TIMEOUT_S = 30.0


class LockstepWireError(RuntimeError):
    """A wire did not carry what its sender announced (or carried it at another time)."""


def owner(computer: str) -> str:
    return OWNER.get(computer, "plant")


class AnnouncingLink:
    """A sender-side `Link` that also announces each send (time, size, delivery times):
    the receiver advances its replica of a shared medium with it (CAN) and schedules the
    deliveries."""

    def __init__(self, link: Link, out: list, key: Any) -> None:
        self.link = link
        self.out = out
        self.key = key  # the key of the sending event (`Runner.current`)

    def send(self, now_us: int, nbytes: int) -> list[int]:
        times = self.link.send(now_us, nbytes)
        self.out.append([now_us, nbytes, times, list(self.key())])
        return times

    def __getattr__(self, name: str) -> Any:
        return getattr(self.link, name)


class WireScheduler:
    """Stands in for the scheduler a wire (`protocol.wire`) books its deliveries on: each
    booking is the message leaving on the real transport instead (`transmit(t, payload)`,
    t the delivery time the link model gave). Lockstep: it leaves now, announced with its
    delivery time; realtime: it is held here until that time and leaves then (the receiver
    takes it on arrival — the real transport adds its own few tens of µs)."""

    def __init__(self, sched: Scheduler, transmit: Any, realtime: bool = False) -> None:
        self.sched = sched
        self.clock = sched.clock
        self.transmit = transmit
        self.realtime = realtime

    def at(self, t_us: int, fn: Any, *args: Any, priority: int = 0) -> None:
        if self.realtime:
            self.sched.at(t_us, self.transmit, t_us, *args, priority=PRIO_DELIVERY)
        else:
            self.transmit(t_us, *args)


class SharedEpochClock(WallClock):
    """A `WallClock` whose session time 0 is an instant the supervisor chose (host monotonic
    ns), the same for every process of the session; each computer's tasks still run on their
    own `ClockView` of it (offset, drift)."""

    def start_at(self, epoch_ns: int) -> None:
        self._t0_ns = int(epoch_ns)
        self._started = True


class ComputerNode:
    """The parts of one process: the replica composition, its runner and control channel."""

    role = "plant"

    def __init__(self, cfg: VehicleConfig, out: Path, control: str, mode: str = "lockstep",
                 **octo_kw: Any) -> None:
        self.cfg = cfg
        self.out = out
        self.mode = mode
        self.realtime = mode == "realtime"
        self.dir = out / self.role
        self.dir.mkdir(parents=True, exist_ok=True)
        self.clock: SimClock | SharedEpochClock = SharedEpochClock(autostart=False) \
            if self.realtime else SimClock()
        self.sched = Scheduler(self.clock)
        self.octo = Octorotor(cfg, self.sched, self.dir, **octo_kw)
        rows = [s for s in self.octo.task_table() if owner(s.computer) == self.role]
        self.tasks = self.sched.add_table(rows)
        bind(self.own_parts(), self.tasks)
        self.runner = Runner(self.sched, self.role)
        self.t_end_us = s_to_us(cfg.session.duration_s)
        self.outbox: dict[str, list] = {}
        self.bounds: dict[str, Key] = {}
        self.ctl = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.ctl.connect(b"\0" + control[1:].encode() if control.startswith("@") else control)
        self.reader = LineReader(self.ctl)
        self.grants = 0
        self.wall_s = 0.0

    def own_parts(self) -> list[object]:
        raise NotImplementedError

    def _run_realtime(self) -> None:
        from firmware_sim.computers.realtime import apply_realtime_policy

        msg = self.reader.one()  # {"start": epoch_ns}: session time 0 for every process
        self.realtime_start()
        inputs = self.inputs()
        self.sched.io_wait = lambda timeout_s: _wait_inputs(inputs, timeout_s)
        # The process's real-time policy (SCHED_FIFO, pinning, GC): one call, here.
        self.policy = apply_realtime_policy(self.role, self.cfg, self.sched, self.clock)
        self.clock.start_at(int(msg["start"]))  # type: ignore[union-attr]
        self.sched.run_until(self.t_end_us)

    def _write_timing(self) -> None:
        """timing_<role>.json: this process's tasks on its clock (the supervisor merges)."""
        from firmware_sim.timing_report import build_timing, per_computer_timing

        timing = build_timing(self.mode, self.cfg, self.octo, self.sched)
        policy = getattr(self, "policy", None)
        timing["process"] = {"role": self.role, **(policy.process_block() or {})} \
            if policy is not None else {"role": self.role}
        timing["per_computer"] = per_computer_timing(self.sched, timing["tasks"],
                                                     timing["process"])
        (self.out / f"timing_{self.role}.json").write_text(json.dumps(timing, indent=2)
                                                           + "\n")
        self._write_samples(policy)

    def _write_samples(self, policy: Any) -> None:
        """timing_samples_<role>.npz: this process's release timelines (planned, start, end
        of every release of its tasks) and, realtime, its deliveries, late coarse waits and
        GC passes — what held a late release up happened in the same process, so the
        supervisor keeps them apart per process when it merges (`process_samples`)."""
        import numpy as np

        from firmware_sim.timing_report import release_samples

        arrays = release_samples(self.sched)
        if policy is not None and isinstance(self.clock, WallClock):
            arrays.update(policy.samples(self.clock.epoch_monotonic_us))
        np.savez_compressed(self.out / f"timing_samples_{self.role}.npz", **arrays)

    # -- what a role adds --------------------------------------------------------------------
    def absorb(self, inbox: dict[str, list]) -> None:
        """Read the announced messages from their wires and enter them."""

    def after_grant(self, ran: bool) -> None:
        """After running a grant (e.g. MCU1's status snapshot to MCU2)."""

    def hello_info(self) -> dict[str, Any]:
        return {}

    def inputs(self) -> list[tuple[Any, Any]]:
        """Realtime: (readable, handler) of every input wire; the handler takes what is
        there now (`Scheduler.io_wait` waits on them between deadlines)."""
        return []

    def realtime_start(self) -> None:
        """Realtime: just before session time 0 (e.g. the plant's camera process)."""

    def stop_policy(self) -> None:
        """The timed loop is over: end what the real-time policy started (idle pollers)."""
        policy = getattr(self, "policy", None)
        if policy is not None:
            policy.stop()

    def wind_down(self) -> None:
        self.stop_policy()
        self.octo.close()

    def report(self) -> dict[str, Any]:
        """This process's block of the session's summary (`<role>.json`)."""
        return {}

    # -- the loop ----------------------------------------------------------------------------
    def announce(self, wire: str, item: Any, bound: Key | None = None) -> None:
        self.outbox.setdefault(wire, []).append(item)
        if bound is not None:
            b = self.bounds.get(wire)
            self.bounds[wire] = bound if b is None else min(b, bound)

    def send(self, msg: dict[str, Any]) -> None:
        self.ctl.sendall(encode(msg))

    def run(self) -> dict[str, Any]:
        """Lockstep: take grants until the coordinator ends the session; realtime: run on
        the shared wall clock from the epoch the supervisor gives. Write `<role>.json` (and
        `timing_<role>.json`)."""
        self.send({"hello": self.role, "next": self.runner.next_key(), **self.hello_info()})
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        ended = "completed"
        try:
            while self.realtime:
                self._run_realtime()
                break
            while not self.realtime:
                msg = self.reader.one()
                if "end" in msg:
                    ended = msg["end"]
                    break
                self.absorb(msg["in"])
                before = self.runner.events
                self.runner.run_before(tuple(msg["h"]), self.t_end_us)  # type: ignore[arg-type]
                after = self.runner.next_key()
                self.after_grant(self.runner.events != before)
                self.grants += 1
                out, self.outbox = self.outbox, {}
                bounds, self.bounds = self.bounds, {}
                self.send({"done": after, "out": out, "bounds": bounds})
        finally:
            self.wall_s = time.perf_counter() - wall0
            cpu_s = time.process_time() - cpu0
            self.wind_down()
        rep = {"role": self.role, "ended": ended,
               "sim_time_us": min(self.clock.now_us(), self.t_end_us),
               "grants": self.grants, "wall_s": self.wall_s, "cpu_s": cpu_s,
               "tasks": {n: {"releases": len(t.records) if t.records is not None else None,
                             "missed": t.missed, "overruns": t.overruns}
                         for n, t in self.tasks.items()},
               **self.report()}
        (self.out / f"{self.role}.json").write_text(json.dumps(rep, indent=2) + "\n")
        self._write_timing()
        print(f"{self.role}: {self.mode} session {ended} at {self.clock.now_us() / 1e6:.3f} s "
              f"after {self.grants} grants", file=sys.stderr, flush=True)
        return rep


def _wait_inputs(inputs: list[tuple[Any, Any]], timeout_s: float) -> None:
    if not inputs:
        time.sleep(timeout_s)
        return
    ready, _, _ = select.select([f for f, _ in inputs], [], [], timeout_s)
    for f, handle in inputs:
        if f in ready:
            handle()


def wire_figures(link: Link) -> dict[str, Any]:
    """A link's counts and its delivery latencies (µs) — the KS test compares topologies."""
    st = link.stats
    return {"sent": st.sent, "delivered": st.delivered, "lost": st.lost, "bytes": st.bytes,
            "latency_us": [int(x) for x in link.latencies_us()]}


def read_exactly(read: Any, n: int, what: str) -> bytes:
    """`n` bytes from a serial-like `read(k)` (non-blocking or with a timeout)."""
    buf = b""
    deadline = time.monotonic() + WIRE_TIMEOUT_S
    while len(buf) < n:
        chunk = read(n - len(buf))
        if chunk:
            buf += chunk
        elif time.monotonic() > deadline:
            raise LockstepWireError(f"{what}: {len(buf)} of {n} announced bytes arrived")
    return buf
