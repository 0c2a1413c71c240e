"""Conservative lockstep across processes: each advances only to what it may safely process.

Issue 18's per-computer topology runs the plant, MCU1 and MCU2 as processes of their own,
each with a `Scheduler` on a `SimClock`. One session's in-process order is the order of
*event keys* (session µs, priority at a tie, then the task table's order); across processes
the last part is the computer's *rank* (`RANKS`: MCU1's rows come before MCU2's in the
octorotor's table, and the plant's ties with either are only at priorities neither uses).

A conservative parallel discrete-event simulation (Chandy–Misra–Bryant; ArduPilot's
lock-step SITL is its two-process case): a process may run every event whose key is below
its *horizon*, the least key at which another process could still hand it something —

    H_p = min over q ≠ p of  N_q + L(q → p)

with N_q the key of q's next event and L the least latency of every wire from q to p. The IMU
line's L is the serialisation of one 26-byte frame at its baud; the PWM records, MCU1's
status to MCU2's radio and the shared CAN medium (whose arbitration needs both nodes'
transmissions in order) give L = 0, where H_p = N_q: the two sides then take turns in key
order, as in-process. Each process reports, after a grant, its new N and what it put on each
wire (with the delivery times its sender-side link model computed, as in-process); the
coordinator forwards those announcements with the receiver's next grant, and the receiver
reads exactly that many messages from the real wire before it runs (as the two-process
protocol counts the station's datagrams).

This module holds the keys, the coordinator's bookkeeping (pure: no sockets) and
`run_before`, which runs one `Scheduler` up to a key.
"""

from __future__ import annotations

import heapq
import json
from dataclasses import dataclass, field
from typing import Any

from protocol.scheduler import Scheduler, Task

#: A key: (session µs, priority, rank). Comparing keys is comparing tuples.
Key = tuple[int, int, int]
#: Tie order between the computers at one (µs, priority) — the octorotor's table order.
RANKS = {"mcu1": 0, "mcu2": 1, "plant": 2}
INF: Key = (1 << 62, 1 << 30, 1 << 30)


def key_of(t_us: int, prio: int, role: str) -> Key:
    return (int(t_us), int(prio), RANKS[role])


def next_key(sched: Scheduler, role: str) -> Key:
    """The key of the next queued event of `sched` (INF if none)."""
    heap = sched._heap  # noqa: SLF001 - read-only peek at the queue's head
    if not heap:
        return INF
    return key_of(heap[0][0], heap[0][1], role)


class Runner:
    """Runs a `Scheduler` on SimClock event by event up to a key; knows the key of the event
    being run (a PWM record or a status snapshot carries it to the other processes)."""

    def __init__(self, sched: Scheduler, role: str) -> None:
        self.sched = sched
        self.role = role
        self.rank = RANKS[role]
        self.current: Key = (0, -1, self.rank)
        self.events = 0  # events run (a physics batch counts once)

    def run_before(self, limit: Key, t_end_us: int) -> None:
        """Run every event with key < `limit` and time ≤ `t_end_us` (the session's end, as
        `Scheduler.run_until`); the same releases and records as `run_until`."""
        sched = self.sched
        heap = sched._heap  # noqa: SLF001 - the scheduler's own loop, bounded by a key
        clock = sched.clock
        rank = self.rank
        while heap and not sched.stopped:
            t, prio = heap[0][0], heap[0][1]
            if t > t_end_us or (t, prio, rank) >= limit:
                break
            t, prio, _, item, payload = heapq.heappop(heap)
            self.current = (t, prio, rank)
            self.events += 1
            now = clock.sleep_until(t)
            if not isinstance(item, Task):
                item(*payload)
                continue
            if item.batch:
                # The physics step (priority 0): back to back while before every other event
                # and below the limit — its own bound in whole µs.
                end = limit[0] if (prio, rank) < (limit[1], limit[2]) else limit[0] - 1
                sched._run_batch(item, t, prio, min(end, t_end_us))  # noqa: SLF001
                continue
            nxt = sched._release(item, t, now, payload)  # noqa: SLF001
            if nxt is not None:
                sched._push(nxt, prio, item, None)  # noqa: SLF001

    def next_key(self) -> Key:
        return next_key(self.sched, self.role)


# -- the coordinator's bookkeeping -----------------------------------------------------------
@dataclass
class Member:
    """What the coordinator knows of one process."""

    role: str
    next: Key = INF  # a lower bound of its next event's key (exact after its last report)
    exact: bool = True  # no announcement has reached it since its last report
    running: bool = False
    inbox: dict[str, list] = field(default_factory=dict)  # announcements for its next grant
    pending: Key = INF  # the least key the inbox's announcements cause


class Coordinator:
    """Horizons and announcements of a set of processes (`lookahead_us[(q, p)]`: the least
    latency of every wire q → p; pairs absent have no wire). No sockets: the supervisor
    moves the messages."""

    def __init__(self, roles: list[str], lookahead_us: dict[tuple[str, str], int],
                 routes: dict[str, str], t_end_us: int) -> None:
        """`routes`: wire name → receiving role."""
        self.members = {r: Member(r) for r in roles}
        self.lookahead_us = lookahead_us
        self.routes = routes
        self.t_end_us = t_end_us
        self.grants = 0

    def horizon(self, p: str) -> Key:
        h = INF
        for q, m in self.members.items():
            if q == p or (q, p) not in self.lookahead_us:
                continue
            la = self.lookahead_us[(q, p)]
            k = m.next if la == 0 else (m.next[0] + la, -1, -1)
            if m.next == INF:
                k = INF
            h = min(h, k)
        return h

    def report(self, role: str, nxt: Key, out: dict[str, list], bounds: dict[str, Key]) -> None:
        """`role` finished its grant: its next key and its announcements per wire; `bounds`:
        per wire, the least key its announcements cause at the receiver."""
        m = self.members[role]
        m.running = False
        m.next = min(tuple(nxt), m.pending)  # type: ignore[assignment]
        for wire, items in out.items():
            if not items:
                continue
            dst = self.members[self.routes[wire]]
            dst.inbox.setdefault(wire, []).extend(items)
            dst.exact = False
            b = tuple(bounds.get(wire, (0, -1, -1)))
            dst.pending = min(dst.pending, b)  # type: ignore[assignment]
            dst.next = min(dst.next, b)  # type: ignore[assignment]

    def grantable(self) -> list[tuple[str, Key, dict[str, list]]]:
        """The grants to send now: (role, horizon, announcements) for every idle process
        that has announcements to take or an event below its horizon."""
        out = []
        for role, m in self.members.items():
            if m.running:
                continue
            h = self.horizon(role)
            if not m.inbox and m.exact and (m.next >= h or m.next[0] > self.t_end_us):
                continue
            m.running = True
            inbox, m.inbox = m.inbox, {}
            m.pending = INF
            m.exact = True
            out.append((role, h, inbox))
            self.grants += 1
        return out

    def finished(self) -> bool:
        """Every process idle, nothing announced, every next event past the end."""
        return all(not m.running and not m.inbox and m.exact and m.next[0] > self.t_end_us
                   for m in self.members.values())

    def stuck(self) -> bool:
        """Every process idle and none can be granted (a bug: the keys would deadlock)."""
        return all(not m.running for m in self.members.values()) and not self.finished()


# -- the control channel: one JSON object per line -------------------------------------------
def encode(msg: dict[str, Any]) -> bytes:
    return (json.dumps(msg, separators=(",", ":")) + "\n").encode()


class LineReader:
    """Whole JSON lines from a stream socket (a child's or the supervisor's end)."""

    def __init__(self, sock: Any) -> None:
        self.sock = sock
        self.buf = b""

    def messages(self) -> list[dict[str, Any]]:
        """Read what is there (one recv); [] … raises EOFError when the peer has closed."""
        data = self.sock.recv(1 << 16)
        if not data:
            raise EOFError("peer closed the control channel")
        self.buf += data
        *lines, self.buf = self.buf.split(b"\n")
        return [json.loads(line) for line in lines if line]

    def one(self) -> dict[str, Any]:
        """Block for the next message."""
        while b"\n" not in self.buf:
            data = self.sock.recv(1 << 16)
            if not data:
                raise EOFError("peer closed the control channel")
            self.buf += data
        line, self.buf = self.buf.split(b"\n", 1)
        return json.loads(line)
