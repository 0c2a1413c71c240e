"""The link model: when (and whether) a message sent on a wire arrives.

One model serves every wire of the system — the IMU serial line, the CAN bus, the USB video
link and the modem. A message of n bytes sent at t is delivered at

    t_deliver = t_tx_end + propagation + jitter,   t_tx_end = max(t, channel busy) + n·bits/baud

i.e. bytes queue FIFO behind earlier bytes on the channel (serialisation), then travel. Loss is
independent (Bernoulli) or bursty (Gilbert–Elliott); duplication and reordering are options;
two links may share one `Channel` (half duplex). The model is a pure function of the send times
and a seeded RNG, so runs on `SimClock` repeat bit for bit; the same code runs on `WallClock`.
"""

from __future__ import annotations

import math
import zlib
from bisect import bisect_left
from dataclasses import dataclass

import numpy as np

from protocol.stats import IntHistogram

#: Delivery records a link keeps raw: those of the last RECORDS_KEEP_US of send time, at most
#: 2 × RECORDS_KEEP; checked every FOLD_CHECK_EVERY new records.
RECORDS_KEEP = 16_384
RECORDS_KEEP_US = 120_000_000
FOLD_CHECK_EVERY = 1024


@dataclass(frozen=True)
class LinkConfig:
    """Every field of one wire's model (all times µs)."""

    baud: float = 0.0  # bit/s on the wire; 0 = serialisation not modelled
    bits_per_byte: float = 10.0  # 8N1 UART = 10; CAN frames set their own bit count
    overhead_bytes: int = 0  # framing bytes added to every message
    propagation_us: int = 0
    jitter: str = "none"  # none | normal | lognormal | empirical
    jitter_mean_us: float = 0.0  # normal: mean; lognormal: mean of the delay added
    jitter_std_us: float = 0.0
    jitter_table_us: tuple[float, ...] = ()  # empirical: samples drawn uniformly
    loss: str = "none"  # none | bernoulli | gilbert_elliott
    loss_probability: float = 0.0  # bernoulli
    ge_p_good_to_bad: float = 0.0  # Gilbert–Elliott transition probabilities per message
    ge_p_bad_to_good: float = 1.0
    ge_loss_good: float = 0.0
    ge_loss_bad: float = 1.0
    duplicate_probability: float = 0.0
    reorder_probability: float = 0.0  # a reordered message may overtake earlier ones
    in_order: bool = True  # jitter never reorders unless reorder_probability > 0
    # Scheduled outages, [[t0_s, t1_s], ...] of session time: everything sent in [t0, t1) is
    # lost (deterministic, no RNG draw) — a radio out of range, a cable pulled.
    outages_s: tuple[tuple[float, float], ...] = ()
    # The sender's transmit buffer (bytes not yet on the wire, the one being sent included):
    # a message that does not fit is dropped before the wire (`LinkStats.overflow`, no RNG
    # draw) — as a radio's serial buffer overruns. 0 = unbounded.
    tx_buffer_bytes: int = 0

    def __post_init__(self) -> None:
        if self.baud < 0:
            raise ValueError("baud must be ≥ 0")
        if self.bits_per_byte <= 0:
            raise ValueError("bits_per_byte must be > 0")
        for name in ("propagation_us", "overhead_bytes", "jitter_std_us", "tx_buffer_bytes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")
        if self.jitter not in ("none", "normal", "lognormal", "empirical"):
            raise ValueError(f"jitter must be none|normal|lognormal|empirical, not {self.jitter!r}")
        if self.jitter == "empirical" and not self.jitter_table_us:
            raise ValueError("jitter = 'empirical' needs jitter_table_us")
        if self.loss not in ("none", "bernoulli", "gilbert_elliott"):
            raise ValueError(f"loss must be none|bernoulli|gilbert_elliott, not {self.loss!r}")
        for name in ("loss_probability", "ge_p_good_to_bad", "ge_p_bad_to_good", "ge_loss_good",
                     "ge_loss_bad", "duplicate_probability", "reorder_probability"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be within [0, 1]")
        for t0, t1 in self.outages_s:
            if not 0.0 <= t0 < t1:
                raise ValueError(f"outages_s windows must be [t0_s, t1_s] with 0 ≤ t0 < t1, "
                                 f"not [{t0}, {t1}]")

    def serialisation_us(self, nbytes: int) -> int:
        """Time the bytes of one message occupy the wire, rounded up to whole µs."""
        if self.baud <= 0:
            return 0
        return math.ceil((nbytes + self.overhead_bytes) * self.bits_per_byte * 1e6 / self.baud)


@dataclass
class Channel:
    """A physical channel; links sharing one (half duplex) queue behind each other's bytes."""

    busy_until_us: int = 0


@dataclass
class Delivery:
    """One message's fate on a link (the timing report is built from these)."""

    send_us: int
    tx_start_us: int
    tx_end_us: int
    deliver_us: int | None  # None = lost
    nbytes: int
    duplicate: bool = False


@dataclass
class LinkStats:
    """Counters of one link."""

    sent: int = 0
    delivered: int = 0
    lost: int = 0
    duplicated: int = 0
    bytes: int = 0
    outage_lost: int = 0  # of `lost`, those sent during a scheduled outage
    overflow: int = 0  # of `lost`, those the full transmit buffer refused (never on the wire)


def _stable_seed(seed: int, name: str) -> int:
    return (int(seed) * 1_000_003 + zlib.crc32(name.encode())) & 0xFFFFFFFF


class Link:
    """A one-directional wire with its own seeded RNG and delivery records."""

    def __init__(self, name: str, config: LinkConfig, seed: int = 0,
                 channel: Channel | None = None, keep_records: bool = True) -> None:
        self.name = name
        self.config = config
        self.channel = channel if channel is not None else Channel()
        self.rng = np.random.default_rng(_stable_seed(seed, name))
        self.stats = LinkStats()
        self.records: list[Delivery] = []
        self.keep_records = keep_records
        # Bounded memory: `records` keeps the deliveries of the last RECORDS_KEEP_US of send
        # time (at most 2 × RECORDS_KEEP); older ones are folded into an exact latency
        # histogram (`latencies_us`, `latency_histogram` still cover every message).
        self.records_keep = RECORDS_KEEP
        self.records_keep_us = RECORDS_KEEP_US
        self._fold_check_at = FOLD_CHECK_EVERY
        self.folded_latency_us: IntHistogram | None = None
        self.folded_records = 0
        self._last_deliver_us = 0
        self._ge_bad = False
        self._outages_us = tuple((int(round(t0 * 1e6)), int(round(t1 * 1e6)))
                                 for t0, t1 in config.outages_s)
        if config.jitter == "lognormal" and config.jitter_mean_us > 0:
            m, s = config.jitter_mean_us, max(config.jitter_std_us, 1e-9)
            self._ln_sigma = math.sqrt(math.log(1.0 + (s * s) / (m * m)))
            self._ln_mu = math.log(m) - 0.5 * self._ln_sigma**2
        else:
            self._ln_sigma = self._ln_mu = 0.0

    # -- the model -------------------------------------------------------------------------
    def _jitter_us(self) -> float:
        c = self.config
        if c.jitter == "none":
            return 0.0
        if c.jitter == "normal":
            return max(0.0, self.rng.normal(c.jitter_mean_us, c.jitter_std_us))
        if c.jitter == "lognormal":
            if c.jitter_mean_us <= 0:
                return 0.0
            return float(self.rng.lognormal(self._ln_mu, self._ln_sigma))
        table = c.jitter_table_us
        return float(table[int(self.rng.integers(len(table)))])

    def _lost(self) -> bool:
        c = self.config
        if c.loss == "none":
            return False
        if c.loss == "bernoulli":
            return bool(self.rng.random() < c.loss_probability)
        # Gilbert–Elliott: two-state Markov chain stepped once per message.
        if self._ge_bad:
            if self.rng.random() < c.ge_p_bad_to_good:
                self._ge_bad = False
        elif self.rng.random() < c.ge_p_good_to_bad:
            self._ge_bad = True
        p = c.ge_loss_bad if self._ge_bad else c.ge_loss_good
        return bool(self.rng.random() < p)

    def _in_outage(self, t_us: int) -> bool:
        return any(t0 <= t_us < t1 for t0, t1 in self._outages_us)

    def send(self, now_us: int, nbytes: int) -> list[int]:
        """Model one message of `nbytes` sent at `now_us`; return its delivery time(s).

        An empty list means lost; two entries mean duplicated. The channel stays busy for the
        message's serialisation time whether or not it is lost (the bytes were on the wire).
        """
        c = self.config
        ch = self.channel
        if len(self.records) >= self._fold_check_at:
            self._fold_records(now_us)
        if c.tx_buffer_bytes and c.baud > 0 and self._overflows(now_us, nbytes):
            self.stats.sent += 1
            self.stats.lost += 1
            self.stats.overflow += 1
            if self.keep_records:
                self.records.append(Delivery(now_us, now_us, now_us, None, nbytes))
            return []
        tx_start = now_us if now_us > ch.busy_until_us else ch.busy_until_us
        tx_end = tx_start + c.serialisation_us(nbytes)
        ch.busy_until_us = tx_end
        self.stats.sent += 1
        self.stats.bytes += nbytes
        if self._outages_us and self._in_outage(now_us):
            self.stats.outage_lost += 1
            self.stats.lost += 1
            if self.keep_records:
                self.records.append(Delivery(now_us, tx_start, tx_end, None, nbytes))
            return []
        if self._lost():
            self.stats.lost += 1
            if self.keep_records:
                self.records.append(Delivery(now_us, tx_start, tx_end, None, nbytes))
            return []
        deliver = tx_end + c.propagation_us + int(round(self._jitter_us()))
        reordered = c.reorder_probability > 0 and self.rng.random() < c.reorder_probability
        if c.in_order and not reordered and deliver < self._last_deliver_us:
            deliver = self._last_deliver_us
        if not reordered:
            self._last_deliver_us = max(self._last_deliver_us, deliver)
        times = [deliver]
        self.stats.delivered += 1
        if self.keep_records:
            self.records.append(Delivery(now_us, tx_start, tx_end, deliver, nbytes))
        if c.duplicate_probability > 0 and self.rng.random() < c.duplicate_probability:
            dup = deliver + c.serialisation_us(nbytes)
            times.append(dup)
            self.stats.duplicated += 1
            if self.keep_records:
                self.records.append(Delivery(now_us, tx_start, tx_end, dup, nbytes, True))
        return times

    def _overflows(self, now_us: int, nbytes: int) -> bool:
        """Would `nbytes` more overrun the transmit buffer at `now_us`?"""
        c = self.config
        waiting_us = self.channel.busy_until_us - now_us
        waiting = math.ceil(waiting_us * c.baud / (c.bits_per_byte * 1e6)) if waiting_us > 0 \
            else 0
        return waiting + nbytes + c.overhead_bytes > c.tx_buffer_bytes

    def _fold_records(self, now_us: int) -> None:
        """Fold records sent before now − `records_keep_us` (and beyond 2 × `records_keep`)
        into `folded_latency_us`."""
        recs = self.records
        count = bisect_left(recs, now_us - self.records_keep_us, key=lambda r: r.send_us)
        if len(recs) >= 2 * self.records_keep:
            count = max(count, len(recs) - self.records_keep)
        self._fold_check_at = len(recs) - count + FOLD_CHECK_EVERY
        if count <= 0:
            return
        if self.folded_latency_us is None:
            self.folded_latency_us = IntHistogram()
        self.folded_latency_us.add(self._raw_latencies(self.records[:count]))
        del self.records[:count]
        self.folded_records += count

    @staticmethod
    def _raw_latencies(records: list[Delivery]) -> np.ndarray:
        return np.array([r.deliver_us - r.send_us for r in records
                         if r.deliver_us is not None and not r.duplicate], dtype=np.int64)

    def latency_histogram(self) -> IntHistogram:
        """Exact histogram of every send → delivery latency (folded and raw)."""
        h = self.folded_latency_us.copy() if self.folded_latency_us is not None \
            else IntHistogram()
        h.add(self._raw_latencies(self.records))
        return h

    def latencies_us(self) -> np.ndarray:
        """Send → delivery latency of every delivered, non-duplicate message.

        In send order while nothing has been folded (sessions of up to ~2 × 65 536 messages
        on this link); afterwards the folded ones come first, in increasing order.
        """
        raw = self._raw_latencies(self.records)
        if self.folded_latency_us is None:
            return raw
        return np.concatenate([self.folded_latency_us.samples(), raw])


def default_modem() -> LinkConfig:
    """The session's modem (`[modem]` defaults; both ends of it need the same figures). The
    paper gives no modem figures: a 57 600-baud 8N1 serial radio with 5 ms turnaround and a
    4 kB transmit buffer — a transmitter flooding the channel past the baud loses its excess
    there (docs/architecture.md, "The modem under load")."""
    return LinkConfig(baud=57600, bits_per_byte=10, propagation_us=5000, tx_buffer_bytes=4096)


PRESETS: dict[str, LinkConfig] = {
    "ideal": LinkConfig(),
    # A 9600-baud serial modem (8N1), a few ms of radio turnaround.
    "modem9600": LinkConfig(baud=9600, bits_per_byte=10, propagation_us=5000),
    # A SiK-style 57600-baud telemetry radio: TDM framing adds delay and jitter.
    "sik57600": LinkConfig(baud=57600, bits_per_byte=10, propagation_us=10000,
                           jitter="lognormal", jitter_mean_us=4000, jitter_std_us=3000),
}
