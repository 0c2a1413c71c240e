"""A radio's transmit queue: which frame goes on a narrow serial wire next, and when.

The modem's wire carries one frame at a time at `baud` (`protocol.link.LinkConfig`
serialisation, the same formula the `Link` model uses). In front of it this sender keeps one
bounded FIFO per *traffic class*; classes are served by strict priority (their order), never
preempting a frame already on the wire, and a class may draw on a `TokenBucket` that caps its
share of the wire. So the sender knows, at every instant, whether the wire is free and which
frame starts next:

    next start = min over classes of max(wire free, head offered, head's bucket ready);
    at that instant the highest-priority class whose head may start sends it.

A class may also *yield* (`yield_bucket`): while any lower class has a frame waiting, its
bytes come from that bucket, so a class that alone would fill the wire (fixes on a 9 600-baud
modem) leaves the lower ones their share instead of starving them; with nothing waiting below
it, it is not metered at all (the wire is not wasted).

Per class: a bound on queued frames (a frame offered to a full queue is dropped and counted,
``queue_full``), optionally *newest wins* (a queued, not yet started frame with the same key is
dropped when a newer one is offered, ``superseded`` — never sent late; a frame without a key,
None, supersedes nothing; the order of the others is kept), and per frame an
optional expiry (a frame whose turn comes after it is dropped then, ``expired``). A frame
larger than its class's bucket could never start (``too_large``).

The sender is a pure function of what is offered when: it has no clock and no thread. A host
calls `offer(t, …)` and `advance(t)` with its own times (session µs on `SimClock`, the host
clock in realtime), collects what started with `take()` and asks `next_release_us()` when to
come back. The same decisions follow from the same offers in every mode, bit for bit.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from protocol.link import LinkConfig
from protocol.scheduler import PRIO_DELIVERY
from protocol.stats import IntHistogram, dist_from_hist
from protocol.token_bucket import TokenBucket

DROP_CAUSES = ("superseded", "queue_full", "expired", "too_large")


@dataclass(frozen=True)
class TrafficClass:
    """One queue of the sender; priority is its position in the sender's class list."""

    name: str
    queue_frames: int  # at most this many frames wait (not counting the one on the wire)
    newest_wins: bool = False  # a newer frame with the same key (not None) drops an older
    bucket: str | None = None  # name of the TokenBucket this class's bytes come from
    # …and while a lower class waits, from this one too (see the module docstring).
    yield_bucket: str | None = None

    def __post_init__(self) -> None:
        if self.queue_frames < 1:
            raise ValueError(f"{self.name}: queue_frames must be ≥ 1")


@dataclass
class _Queued:
    t_us: int
    frame: bytes
    key: Any
    expires_us: int | None


@dataclass
class ClassStats:
    """What one class offered, sent and dropped (frames and bytes) and how long frames
    waited (offer → start on the wire, µs; exact, bounded memory)."""

    offered: int = 0
    offered_bytes: int = 0
    sent: int = 0
    sent_bytes: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_CAUSES, 0))
    dropped_bytes: int = 0
    delay_us: IntHistogram = field(default_factory=IntHistogram)
    _pending: list[int] = field(default_factory=list)

    def waited(self, us: int) -> None:
        self._pending.append(us)
        if len(self._pending) >= 1024:
            self.flush()

    def flush(self) -> None:
        if self._pending:
            self.delay_us.add(self._pending)
            self._pending = []


class ModemSender:
    """Priority classes, token buckets and bounded queues in front of one serial wire."""

    def __init__(self, wire: LinkConfig, classes: Sequence[TrafficClass],
                 buckets: dict[str, TokenBucket] | None = None) -> None:
        self.wire = wire
        self.classes = tuple(classes)
        self.buckets = dict(buckets or {})
        names = [c.name for c in self.classes]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate class names in {names}")
        for c in self.classes:
            for b in (c.bucket, c.yield_bucket):
                if b is not None and b not in self.buckets:
                    raise ValueError(f"{c.name}: no token bucket {b!r}")
        self._index = {c.name: i for i, c in enumerate(self.classes)}
        self._queues: list[deque[_Queued]] = [deque() for _ in self.classes]
        self.stats = {c.name: ClassStats() for c in self.classes}
        self.busy_until_us = 0  # the wire carries the last frame started until then
        self.now_us = 0  # the latest time the sender has been advanced to
        self._out: list[tuple[int, bytes, str]] = []

    # -- inputs ----------------------------------------------------------------------------
    def offer(self, t_us: int, frame: bytes, cls: str, key: Any = None,
              expires_us: int | None = None) -> None:
        """Queue `frame` in class `cls` at `t_us` (≥ the last time seen; earlier is taken as
        then). Frames that start at `t_us` or before are released first, so the offer only
        competes from `t_us` on."""
        i = self._index[cls]
        c = self.classes[i]
        t_us = max(int(t_us), self.now_us)
        self._run(t_us, inclusive=False)
        st = self.stats[cls]
        n = len(frame)
        st.offered += 1
        st.offered_bytes += n
        q = self._queues[i]
        if c.newest_wins and key is not None:
            for old in [e for e in q if e.key == key]:
                q.remove(old)
                self._drop(st, "superseded", len(old.frame))
        if c.bucket is not None and n > self.buckets[c.bucket].burst_bytes:
            self._drop(st, "too_large", n)
        elif len(q) >= c.queue_frames:
            self._drop(st, "queue_full", n)
        else:
            q.append(_Queued(t_us, frame, key, expires_us))
        self._run(t_us, inclusive=True)

    def advance(self, t_us: int) -> None:
        """Release every frame that starts at or before `t_us`."""
        self._run(max(int(t_us), self.now_us), inclusive=True)

    def take(self) -> list[tuple[int, bytes, str]]:
        """(start µs, frame, class) of every frame released since the last call, in order."""
        out, self._out = self._out, []
        return out

    def next_release_us(self) -> int | None:
        """When the next queued frame starts if nothing else is offered (None: queue empty;
        the frame whose turn that is may turn out expired: then nothing starts then)."""
        nxt = self._next()
        return None if nxt is None else nxt[0]

    def queued(self, cls: str) -> int:
        return len(self._queues[self._index[cls]])

    # -- the schedule ----------------------------------------------------------------------
    def _drop(self, st: ClassStats, cause: str, nbytes: int) -> None:
        st.dropped[cause] += 1
        st.dropped_bytes += nbytes

    def _yields(self, i: int) -> bool:
        """Does class i draw on its yield bucket now (a lower class has a frame waiting)?"""
        return self.classes[i].yield_bucket is not None and \
            any(self._queues[j] for j in range(i + 1, len(self._queues)))

    def _start_of(self, i: int, e: _Queued, wire_free: int) -> int:
        t = max(wire_free, e.t_us)
        c = self.classes[i]
        n = len(e.frame)
        if c.bucket is not None:
            ready = self.buckets[c.bucket].ready_us(t, n)
            assert ready is not None  # frames larger than the bucket were refused by `offer`
            t = ready
        if self._yields(i):
            ready = self.buckets[c.yield_bucket].ready_us(t, n)  # type: ignore[index]
            if ready is not None:  # a frame larger than the yield bucket is not held back
                t = ready
        return t

    def _next(self) -> tuple[int, int] | None:
        """(start µs, class index) of the head whose turn on the wire comes next: the
        earliest start, and at one instant the highest-priority class."""
        wire_free = max(self.busy_until_us, self.now_us)
        best: tuple[int, int] | None = None
        for i, q in enumerate(self._queues):
            if q:
                start = self._start_of(i, q[0], wire_free)
                if best is None or start < best[0]:
                    best = (start, i)
        return best

    def _run(self, until_us: int, inclusive: bool) -> None:
        while True:
            nxt = self._next()
            if nxt is None or nxt[0] > until_us or (not inclusive and nxt[0] == until_us):
                break
            start, i = nxt
            e = self._queues[i].popleft()
            c = self.classes[i]
            n = len(e.frame)
            if e.expires_us is not None and start > e.expires_us:
                self._drop(self.stats[c.name], "expired", n)  # its turn came too late
                continue
            if c.bucket is not None:
                self.buckets[c.bucket].take(start, n)
            if self._yields(i):
                yb = self.buckets[c.yield_bucket]  # type: ignore[index]
                if yb.ready_us(start, n) == start:
                    yb.take(start, n)
            self.busy_until_us = start + self.wire.serialisation_us(n)
            self.now_us = start
            st = self.stats[c.name]
            st.sent += 1
            st.sent_bytes += n
            st.waited(start - e.t_us)
            self._out.append((start, e.frame, c.name))
        self.now_us = max(self.now_us, until_us)

    # -- figures ---------------------------------------------------------------------------
    def capacity_Bps(self) -> float | None:
        """The wire's bytes per second (None: serialisation not modelled)."""
        w = self.wire
        return w.baud / w.bits_per_byte if w.baud > 0 else None

    def report(self) -> dict[str, Any]:
        """Per class: frames and bytes offered / sent / dropped (by cause), still queued,
        and the queueing delay (offer → start on the wire) in ms: n, mean, p50, p99, max."""
        classes = {}
        for i, c in enumerate(self.classes):
            st = self.stats[c.name]
            st.flush()
            d = dist_from_hist(st.delay_us, 1e-3)
            classes[c.name] = {
                "priority": i, "queue_frames": c.queue_frames, "newest_wins": c.newest_wins,
                "bucket": c.bucket,
                "offered": st.offered, "offered_bytes": st.offered_bytes,
                "sent": st.sent, "sent_bytes": st.sent_bytes,
                "dropped": dict(st.dropped), "dropped_bytes": st.dropped_bytes,
                "queued_at_end": len(self._queues[i]),
                "queue_delay_ms": {k: d[k] for k in ("n", "mean", "p50", "p99", "max")},
            }
        return {"capacity_Bps": self.capacity_Bps(),
                "buckets": {n: {"rate_Bps": b.rate_Bps, "burst_bytes": b.burst_bytes}
                            for n, b in self.buckets.items()},
                "classes": classes}


class WakeTimer:
    """Calls `fn(t)` at the latest time `request`ed on a `protocol.scheduler.Scheduler`.

    A host of a `ModemSender` asks for a wake-up at `next_release_us()` after every change;
    an earlier request that a later one replaced still fires, and is ignored then.
    """

    def __init__(self, sched: Any, fn: Callable[[int], None],
                 priority: int = PRIO_DELIVERY) -> None:
        self.sched = sched
        self.fn = fn
        self.priority = priority
        self.wanted_us: int | None = None

    def request(self, t_us: int | None) -> None:
        if t_us is not None and t_us != self.wanted_us:
            self.sched.at(t_us, self._fire, t_us, priority=self.priority)
        self.wanted_us = t_us

    def _fire(self, t_us: int) -> None:
        if t_us == self.wanted_us:
            self.wanted_us = None
            self.fn(t_us)
