"""The modem sender (`protocol.modem_sender`) against an independent µs-by-µs simulation.

The sender jumps from decision to decision; the reference below walks every microsecond and
at each one asks the obvious questions (is the wire free? which class heads may start now?
which has the highest priority?), with its own token bucket that gains `rate` micro-bytes
per µs, and asks them again after each frame offered. Random offers (sizes, classes, keys,
expiries, bursts and quiet spells) must give the same start times, the same drops and the
same counts — and the same again however the host's `advance` calls are spaced (the
schedule may not depend on when the host looks).
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass

import pytest

from protocol.link import Link, LinkConfig
from protocol.modem_sender import ModemSender, TrafficClass
from protocol.token_bucket import UB, TokenBucket

WIRE = LinkConfig(baud=57600, bits_per_byte=10)
CLASSES = (TrafficClass("fix", 1, newest_wins=True), TrafficClass("own", 3),
           TrafficClass("gcs", 4, bucket="gcs"))
RATE, BURST = 1440, 300  # bytes/s, bytes


@dataclass
class Offer:
    t_us: int
    cls: str
    n: int
    key: int
    expires_us: int | None
    tag: int


def reference(offers: list[Offer], t_end: int) -> tuple[list[tuple[int, int]], dict]:
    """µs-by-µs: returns [(start µs, tag)] and {class: {cause: n}} of the drops.

    Offers are handed over one after another: one given to an idle wire starts at once, so a
    second one offered in the same µs finds the wire busy (as a radio does); one offered at
    the µs the wire frees competes with the frames waiting for it."""
    queues = {c.name: deque() for c in CLASSES}
    drops = {c.name: {"superseded": 0, "queue_full": 0, "expired": 0} for c in CLASSES}
    tokens_ub = BURST * UB
    busy_until = 0
    starts = []
    pending = deque(sorted(offers, key=lambda o: o.t_us))  # stable: offer order at a tie

    def start_what_may(t: int) -> None:
        nonlocal tokens_ub, busy_until
        while busy_until <= t:
            chosen = None
            for c in CLASSES:  # priority order
                q = queues[c.name]
                if q and (c.bucket is None or tokens_ub >= q[0].n * UB):
                    chosen = c
                    break
            if chosen is None:
                return
            o = queues[chosen.name].popleft()
            if o.expires_us is not None and t > o.expires_us:
                drops[chosen.name]["expired"] += 1
                continue
            if chosen.bucket is not None:
                tokens_ub -= o.n * UB
            busy_until = t + WIRE.serialisation_us(o.n)
            starts.append((t, o.tag))

    for t in range(t_end):
        if t > 0:
            tokens_ub = min(BURST * UB, tokens_ub + RATE)
        if not (pending and pending[0].t_us == t):
            start_what_may(t)
        while pending and pending[0].t_us == t:  # an offer competes from its own µs on
            o = pending.popleft()
            c = next(c for c in CLASSES if c.name == o.cls)
            q = queues[o.cls]
            if c.newest_wins:
                for old in [e for e in q if e.key == o.key]:
                    q.remove(old)
                    drops[o.cls]["superseded"] += 1
            if len(q) >= c.queue_frames:
                drops[o.cls]["queue_full"] += 1
            else:
                q.append(o)
            start_what_may(t)
    return starts, drops


def random_offers(seed: int, t_end: int) -> list[Offer]:
    rng = random.Random(seed)
    out, t, tag = [], 0, 0
    while t < t_end - 100_000:
        t += rng.choice((0, 0, 1, 50, 300, 2000, 9000, 30_000))  # bursts and quiet spells
        cls = rng.choice(("fix", "own", "gcs", "gcs", "gcs"))
        n = rng.randint(9, 280)
        exp = t + rng.randint(0, 60_000) if rng.random() < 0.3 else None
        out.append(Offer(t, cls, n, rng.randrange(2), exp, tag))
        tag += 1
    return out


def run_sender(offers: list[Offer], t_end: int, advance_every: int | None
               ) -> tuple[list[tuple[int, int]], ModemSender]:
    s = ModemSender(WIRE, CLASSES, {"gcs": TokenBucket(RATE, BURST)})
    tag_of = {}
    starts = []
    next_look = 0

    def collect() -> None:
        for t, frame, _ in s.take():
            starts.append((t, tag_of[id(frame)]))

    for o in sorted(offers, key=lambda o: o.t_us):
        while advance_every is not None and next_look < o.t_us:
            s.advance(next_look)  # a host that looks often (or not at all)
            collect()
            next_look += advance_every
        frame = bytes(o.n)
        tag_of[id(frame)] = o.tag
        s.offer(o.t_us, frame, o.cls, key=o.key, expires_us=o.expires_us)
        collect()
    s.advance(t_end - 1)
    collect()
    return starts, s


@pytest.mark.parametrize("seed", range(4))
def test_sender_matches_a_microsecond_by_microsecond_simulation(seed: int) -> None:
    t_end = 1_500_000
    offers = random_offers(seed, t_end)
    want, want_drops = reference(offers, t_end)
    for every in (None, 997, 20_000):
        got, s = run_sender(offers, t_end, every)
        assert got == want, f"advance every {every}"
        rep = s.report()["classes"]
        for c in CLASSES:
            d = rep[c.name]["dropped"]
            assert {k: d[k] for k in want_drops[c.name]} == want_drops[c.name], c.name
            assert d["too_large"] == 0
            assert rep[c.name]["offered"] == sum(o.cls == c.name for o in offers)
            assert rep[c.name]["sent"] + sum(d.values()) + rep[c.name]["queued_at_end"] \
                == rep[c.name]["offered"]
    assert len(want) > 50 and sum(sum(d.values()) for d in want_drops.values()) > 5


def test_the_link_model_never_queues_what_the_sender_paced() -> None:
    """Frames handed to `protocol.link.Link` at their start times find the wire idle: the
    two use the same serialisation, so queueing happens in the sender only."""
    offers = random_offers(11, 2_000_000)
    starts, s = run_sender(offers, 2_000_000, None)
    size = {o.tag: o.n for o in offers}
    link = Link("modem_up", WIRE)
    for t, tag in starts:
        link.send(t, size[tag])
    assert all(r.tx_start_us == r.send_us for r in link.records)
    assert any(r.tx_start_us == prev.tx_end_us
               for prev, r in zip(link.records, link.records[1:], strict=False))


def test_priority_without_preemption_and_newest_fix_wins() -> None:
    s = ModemSender(WIRE, CLASSES, {"gcs": TokenBucket(RATE, BURST)})
    big = bytes(280)  # 48 612 µs at 57 600 baud
    s.offer(0, big, "gcs")
    s.offer(100, b"f1" * 24, "fix", key="V")
    s.offer(200, b"h" * 21, "own")
    s.offer(300, b"f2" * 24, "fix", key="V")  # supersedes f1, which never reached the wire
    s.advance(1_000_000)
    got = [(t, f[:2], c) for t, f, c in s.take()]
    ser = WIRE.serialisation_us(280)
    assert got == [(0, b"\0\0", "gcs"), (ser, b"f2", "fix"),
                   (ser + WIRE.serialisation_us(48), b"hh", "own")]
    r = s.report()["classes"]
    assert r["fix"]["dropped"]["superseded"] == 1 and r["fix"]["sent"] == 1
    assert r["fix"]["queue_delay_ms"]["max"] == pytest.approx((ser - 300) / 1000)


def test_a_fix_offered_as_the_wire_frees_goes_before_waiting_traffic() -> None:
    s = ModemSender(WIRE, CLASSES, {"gcs": TokenBucket(RATE, BURST)})
    s.offer(0, bytes(100), "own")
    s.offer(10, b"h" * 21, "own")
    free = WIRE.serialisation_us(100)
    s.offer(free, b"f" * 48, "fix", key="V")
    s.advance(1_000_000)
    assert [(t, f[:1]) for t, f, _ in s.take()] == [
        (0, b"\0"), (free, b"f"), (free + WIRE.serialisation_us(48), b"h")]


def test_the_gcs_share_is_the_buckets_rate() -> None:
    """A GCS that always has frames waiting gets rate × time + burst bytes, no more."""
    s = ModemSender(WIRE, CLASSES, {"gcs": TokenBucket(RATE, BURST)})
    frame = bytes(45)  # a COMMAND_LONG
    t = 0
    sent = 0
    while t < 20_000_000:
        s.offer(t, frame, "gcs")
        sent += sum(len(f) for _, f, _ in s.take())
        t += 20_000  # 50 Hz, 2 250 bytes/s offered against 1 440 allowed
    s.advance(t)
    sent += sum(len(f) for _, f, _ in s.take())
    assert RATE * 20 <= sent <= RATE * 20 + BURST
    assert s.report()["classes"]["gcs"]["dropped"]["queue_full"] > 0


def test_token_bucket_is_exact_and_refuses_an_overdraft() -> None:
    b = TokenBucket(240, 300)
    assert b.ready_us(0, 300) == 0
    b.take(0, 300)
    assert b.ready_us(0, 45) == -(-45 * UB // 240)  # 187 500 µs for 45 bytes at 240 B/s
    with pytest.raises(ValueError):
        b.take(1000, 45)
    assert b.ready_us(0, 301) is None
    with pytest.raises(ValueError):
        TokenBucket(0.5, 300)  # type: ignore[arg-type]
