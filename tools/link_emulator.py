"""`link-emulator` — a UDP proxy that puts the link model between any two MAVLink programs.

    link-emulator --a udpin:127.0.0.1:14560 --b udpout:127.0.0.1:14561 [--preset modem9600]
                  [--config LINK.toml] [--set up.loss_probability=0.1]... [--half-duplex]
                  [--seed N] [--duration S] [--stats-json FILE] [--quiet] [--no-parse]

Every datagram read on side A travels A→B through the "up" `Link`, every datagram read on
side B travels B→A through the "down" `Link` (two independent instances of the model in
`protocol.link`, sharing one `Channel` with `--half-duplex`). A datagram is written to the
other side unchanged — same bytes, same datagram boundaries — at the time the model says it
is delivered, or never if the model loses it (twice if it duplicates it). Typical use, with
MAVProxy talking to a SITL over a 9600-baud modem::

    sitl ... --out udpout:127.0.0.1:14561                # the vehicle side listens on B
    link-emulator --a udpin:127.0.0.1:14560 --b udpout:127.0.0.1:14561 --preset modem9600
    mavproxy.py --master udpout:127.0.0.1:14560          # the GCS side talks to A

Link parameters: `--preset` gives the base `LinkConfig` of both directions; `--config`
names a TOML file whose ``[up]`` and ``[down]`` tables override keys of it (any `LinkConfig`
field); `--set up.KEY=VALUE` / `--set down.KEY=VALUE` override single keys last. Setting a
parameter of a loss or jitter model that is switched off switches that model on: setting
``loss_probability`` implies ``loss = "bernoulli"``, a ``ge_*`` key ``"gilbert_elliott"``,
``jitter_mean_us``/``jitter_std_us`` ``jitter = "normal"``, ``jitter_table_us``
``"empirical"`` — unless the same table also sets ``loss``/``jitter`` itself. An unknown
key or a bad value exits with status 2 and a message naming the dotted key.

The emulator is one thread on `WallClock`: it waits in `select` on both sockets for at most
the time to the next due delivery (never more than 1 ms, and it spins the last
`SPIN_US`), so a datagram leaves within a few tens of µs of its modelled time on an idle
host; how late each one really left is measured and reported. A copy of every datagram is
parsed as MAVLink 2/1 by a `MavlinkEndpoint`, on the way in and on the way out, only to
count messages, message types, parse errors and sequence-number gaps: the parser never
changes or filters what is forwarded, and it runs in the idle time between deliveries so it
does not delay them either. Malformed input is forwarded or lost exactly like good input.
Parsing costs CPU (pymavlink decodes tens of µs per frame): above a few thousand datagrams
per second, `--no-parse` keeps only the datagram counters.

A one-line summary is printed every second (not with `--quiet`); on exit (`--duration`
elapsed, SIGINT or SIGTERM) the full statistics are written to `--stats-json`.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import json
import select
import sys
import threading
from collections import Counter, deque
from pathlib import Path
from typing import Any, TextIO

from protocol.cli_format import DefaultsHelpFormatter
from protocol.clock import US_PER_S, WallClock, s_to_us
from protocol.config import ConfigError, apply_overrides, build, load_toml
from protocol.link import PRESETS, Channel, Link, LinkConfig
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.shutdown import StopRequest
from protocol.transports import Transport, open_transport

PROG = "link-emulator"
DIRECTIONS = ("up", "down")  # up = A→B, down = B→A
POLL_US = 1_000  # longest select wait: bounds the lateness of a datagram that arrives idle
SPIN_US = 200  # the last µs before a delivery are spent polling, not blocked in select
MAX_READ_BURST = 256  # datagrams drained from one socket before deliveries are looked at
DEFAULT_MAX_IN_FLIGHT = 100_000
REPORT_PERIOD_US = US_PER_S
PARSE_SLICE_US = 200  # parsing runs in slices this long, the sockets are polled in between
PARSE_MARGIN_US = 300  # a copy is parsed only if this much time is left before the spin
MAX_PENDING_OBSERVE = 10_000  # copies waiting to be parsed beyond which parsing cannot wait
LATE_WINDOW = 10_000  # lateness percentiles are over the most recent deliveries
_DATAGRAM_SCHEMES = ("udpin", "udp", "udpout")

# A parameter of a model that is off switches it on (see the module docstring).
_IMPLIED_MODEL: dict[str, tuple[str, str]] = {
    "loss_probability": ("loss", "bernoulli"),
    "ge_p_good_to_bad": ("loss", "gilbert_elliott"),
    "ge_p_bad_to_good": ("loss", "gilbert_elliott"),
    "ge_loss_good": ("loss", "gilbert_elliott"),
    "ge_loss_bad": ("loss", "gilbert_elliott"),
    "jitter_mean_us": ("jitter", "normal"),
    "jitter_std_us": ("jitter", "normal"),
    "jitter_table_us": ("jitter", "empirical"),
}


# --------------------------------------------------------------------------------------------
# Configuration


def _with_implied_models(table: dict[str, Any], base: LinkConfig, prefix: str) -> dict[str, Any]:
    """Add ``loss``/``jitter`` to a direction's table when it sets only a model's parameters.

    Without this, ``--set up.loss_probability=0.1`` on a preset whose ``loss`` is "none"
    would be accepted and silently do nothing.
    """
    out = dict(table)
    for selector in ("loss", "jitter"):
        if selector in table or getattr(base, selector) != "none":
            continue
        wanted = {_IMPLIED_MODEL[k][1] for k in table
                  if k in _IMPLIED_MODEL and _IMPLIED_MODEL[k][0] == selector}
        if len(wanted) > 1:
            raise ConfigError(f"{prefix}.{selector}",
                              f"parameters of several models given ({', '.join(sorted(wanted))});"
                              f" set {prefix}.{selector} to choose one")
        if wanted:
            out[selector] = wanted.pop()
    return out


def link_configs(preset: str = "ideal", config_path: str | Path | None = None,
                 overrides: list[str] | None = None) -> dict[str, LinkConfig]:
    """The "up" and "down" `LinkConfig`s from a preset, a TOML file and `--set` overrides.

    Raises `ConfigError` naming the dotted key (``up.baud``) of any unknown key or bad value.
    """
    if preset not in PRESETS:
        raise ConfigError("preset", f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
    table: dict[str, Any] = load_toml(config_path) if config_path is not None else {}
    table = apply_overrides(table, list(overrides or []))
    for key in table:
        if key not in DIRECTIONS:
            raise ConfigError(key, "unknown key (known: down, up); link keys are set per "
                                   "direction, e.g. up.loss_probability")
    base = PRESETS[preset]
    out: dict[str, LinkConfig] = {}
    for d in DIRECTIONS:
        sub = table.get(d, {})
        if not isinstance(sub, dict):
            raise ConfigError(d, f"expected a table, got {type(sub).__name__}")
        out[d] = build(LinkConfig, _with_implied_models(sub, base, d), d, base)
    return out


def describe(cfg: LinkConfig) -> str:
    """A short human description of one direction's model, for the banner."""
    parts = [f"{cfg.baud:g} baud" if cfg.baud > 0 else "no serialisation"]
    if cfg.propagation_us:
        parts.append(f"+{cfg.propagation_us / 1000:g} ms")
    if cfg.jitter != "none":
        parts.append(f"jitter {cfg.jitter}")
    if cfg.loss == "bernoulli":
        parts.append(f"loss {cfg.loss_probability:g}")
    elif cfg.loss == "gilbert_elliott":
        parts.append("loss gilbert_elliott")
    if cfg.duplicate_probability:
        parts.append(f"dup {cfg.duplicate_probability:g}")
    if cfg.reorder_probability:
        parts.append(f"reorder {cfg.reorder_probability:g}")
    return ", ".join(parts)


def _fileno(transport: Transport) -> int:
    """The OS descriptor `select` waits on (UdpTransport keeps its socket in `_sock`)."""
    fileno = getattr(transport, "fileno", None)
    if callable(fileno):
        return int(fileno())
    sock = getattr(transport, "_sock", None)
    if sock is None:
        raise ValueError(f"{transport.name}: no socket to wait on")
    return int(sock.fileno())


def open_datagram_transport(conn_str: str, flag: str) -> Transport:
    """Open a UDP connection string; anything else is refused (ValueError naming the flag).

    The proxy forwards whole datagrams, so it needs transports that keep their boundaries;
    the scheme is checked before anything is opened (a tcp: string must not connect).
    """
    scheme = conn_str.strip().partition(":")[0].lower()
    if scheme not in _DATAGRAM_SCHEMES:
        raise ValueError(f"{flag}: {conn_str!r} is not a UDP connection string; "
                         "use udpin:HOST:PORT, udp:HOST:PORT or udpout:HOST:PORT")
    try:
        transport = open_transport(conn_str)
    except ValueError as e:
        raise ValueError(f"{flag}: {e}") from None
    except OSError as e:  # address in use, unknown host: a bad argument too (exit 2)
        raise ValueError(f"{flag}: cannot open {conn_str!r}: {e.strerror or e}") from None
    if not getattr(transport, "is_datagram", False) or not hasattr(transport, "read_datagram"):
        transport.close()
        raise ValueError(f"{flag}: {conn_str!r} is not a datagram transport; "
                         "use udpin:HOST:PORT, udp:HOST:PORT or udpout:HOST:PORT")
    return transport


# --------------------------------------------------------------------------------------------
# Statistics


class _NullTransport:
    """The transport of a parse-only `MavlinkEndpoint`: it is never read and drops writes."""

    is_datagram = True

    def __init__(self, name: str) -> None:
        self.name = name

    def write(self, data: bytes) -> None:
        """Drop the bytes (the observer never sends)."""

    def read(self, max_bytes: int = 65536) -> bytes:
        """Nothing to read: bytes are fed to the observer explicitly."""
        return b""

    def close(self) -> None:
        """Nothing to release."""


class MavlinkObserver:
    """Counts the MAVLink content of datagrams without touching them.

    Wraps a `MavlinkEndpoint` used only through `feed`, so framing, CRC and sequence-gap
    accounting are the endpoint's own; adds a per-message-type count. Any exception from the
    parser is counted, never propagated: observing must not be able to stop the proxy.
    """

    def __init__(self, name: str) -> None:
        self.endpoint = MavlinkEndpoint(_NullTransport(name), 0, 0, datagram_framing=False)
        self.by_type: Counter[str] = Counter()
        self.observer_errors = 0

    def observe(self, data: bytes) -> None:
        """Parse one datagram (a frame cut off at its end is counted as truncated)."""
        try:
            for m in self.endpoint.feed(data, end_of_datagram=True):
                self.by_type[m.get_type()] += 1
        except Exception:  # see the class docstring
            self.observer_errors += 1

    def stats(self) -> dict[str, Any]:
        """MAVLink-level counters, JSON-ready."""
        ep = self.endpoint
        return {
            "messages": ep.messages_rx,
            "bytes": ep.bytes_rx,
            "bad_frames": ep.bad_frames,
            "crc_errors": ep.crc_errors,
            "parse_errors": ep.parse_errors,
            "truncated_frames": ep.truncated_frames,
            "unknown_messages": ep.unknown_messages,
            "junk_bytes": ep.junk_bytes,
            "seq_lost": ep.lost,
            "seq_duplicates": sum(s.duplicates for s in ep.sources.values()),
            "seq_late": sum(s.late for s in ep.sources.values()),
            "observer_errors": self.observer_errors + ep.internal_errors,
            "by_type": dict(sorted(self.by_type.items())),
        }


@dataclasses.dataclass
class DirectionStats:
    """Datagram counters of one direction, kept by the proxy loop."""

    datagrams_in: int = 0
    bytes_in: int = 0
    datagrams_out: int = 0
    bytes_out: int = 0
    lost: int = 0  # the link model lost it
    duplicated: int = 0  # the link model delivered an extra copy
    overflow: int = 0  # dropped before the model: more than max_in_flight waiting
    write_drops: int = 0  # due, but the output transport could not send it (no peer yet…)
    write_errors: int = 0
    read_errors: int = 0
    empty_datagrams: int = 0  # zero-length datagrams cannot be re-sent; counted, not sent
    in_flight: int = 0
    model_latency_sum_us: int = 0
    model_latency_max_us: int = 0
    late_count: int = 0  # datagrams written, for the lateness figures
    late_sum_us: int = 0
    late_max_us: int = 0
    late_over_1ms: int = 0
    recent_late_us: deque[int] = dataclasses.field(
        default_factory=lambda: deque(maxlen=LATE_WINDOW))

    def to_dict(self) -> dict[str, Any]:
        """Counters plus derived means and lateness percentiles, JSON-ready."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name != "recent_late_us"}
        recent = sorted(self.recent_late_us)
        for q in (50, 99):
            i = min(len(recent) - 1, len(recent) * q // 100)
            d[f"late_p{q}_us"] = recent[i] if recent else 0
        delivered_first = self.datagrams_in - self.lost - self.overflow
        d["model_latency_mean_us"] = (self.model_latency_sum_us / delivered_first
                                      if delivered_first > 0 else 0.0)
        d["late_mean_us"] = self.late_sum_us / self.late_count if self.late_count else 0.0
        return d


class _Direction:
    """One way through the proxy: where datagrams come from, the model, where they go."""

    def __init__(self, name: str, src: Transport, dst: Transport, link: Link) -> None:
        self.name = name
        self.src = src
        self.dst = dst
        self.link = link
        self.stats = DirectionStats()
        self.mav_in = MavlinkObserver(f"{name}.in")
        self.mav_out = MavlinkObserver(f"{name}.out")


# --------------------------------------------------------------------------------------------
# The proxy


class LinkEmulator:
    """The proxy loop between transports `a` and `b` (see the module docstring).

    `run` blocks until `duration_s` has elapsed or `stop()` is called (from another thread
    or a signal handler); it is single-threaded and owns all state, so `stats()` read from
    another thread is a best-effort snapshot.
    """

    def __init__(
        self,
        a: Transport,
        b: Transport,
        up: LinkConfig,
        down: LinkConfig,
        *,
        seed: int = 0,
        half_duplex: bool = False,
        max_in_flight: int = DEFAULT_MAX_IN_FLIGHT,
        clock: WallClock | None = None,
        out: TextIO | None = None,
        observe: bool = True,
    ) -> None:
        self.a = a
        self.b = b
        self.seed = int(seed)
        self.half_duplex = half_duplex
        self.max_in_flight = int(max_in_flight)
        self.clock = clock if clock is not None else WallClock()
        self.out = out  # None = quiet
        self.observe = observe  # parse copies as MAVLink (costs ~0.1 ms of CPU per datagram)
        channel = Channel() if half_duplex else None
        self.up = _Direction(
            "up", a, b, Link("up", up, self.seed, channel, keep_records=False))
        self.down = _Direction(
            "down", b, a, Link("down", down, self.seed, channel, keep_records=False))
        self._by_fd = {_fileno(a): self.up, _fileno(b): self.down}
        self._heap: list[tuple[int, int, _Direction, bytes]] = []
        self._counter = 0
        self._pending: deque[tuple[MavlinkObserver, bytes]] = deque()
        self._stop = threading.Event()
        self._elapsed_us = 0

    # -- control -------------------------------------------------------------------------

    def stop(self) -> None:
        """Ask `run` to return (safe from another thread or a signal handler)."""
        self._stop.set()

    def close(self) -> None:
        """Close both transports."""
        self.a.close()
        self.b.close()

    # -- the loop ------------------------------------------------------------------------

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        """Proxy until `duration_s` elapsed or `stop()`; returns the final statistics.

        Datagrams still in flight at the end are not delivered (counted in `in_flight`).
        """
        clock = self.clock
        start = clock.now_us()
        end = None if duration_s is None else start + s_to_us(duration_s)
        next_report = start + REPORT_PERIOD_US
        fds = list(self._by_fd)
        heap = self._heap
        while not self._stop.is_set():
            now = clock.now_us()
            if heap and heap[0][0] <= now:
                self._release()
                now = clock.now_us()
            self._elapsed_us = now - start
            if end is not None and now >= end:
                break
            if now >= next_report:
                self._report()
                while next_report <= now:
                    next_report += REPORT_PERIOD_US
            if self._pending:
                slack_end = now + PARSE_SLICE_US  # then look at the sockets again
                if heap:
                    slack_end = min(slack_end, heap[0][0] - SPIN_US - PARSE_MARGIN_US)
                self._observe_pending(slack_end)
                now = clock.now_us()
            # Block until SPIN_US before the next delivery (select wakes up late by its timer
            # slack and the scheduler's latency), then poll without blocking until it is due.
            wait = POLL_US
            if heap:
                wait = min(wait, heap[0][0] - now - SPIN_US)
            if end is not None:
                wait = min(wait, end - now)
            if self._pending:
                wait = min(wait, 0)
            wait = max(wait, 0)
            try:
                readable, _, _ = select.select(fds, [], [], wait / US_PER_S)
            except (OSError, ValueError):  # a transport closed under us (close() from a test)
                if self._stop.is_set():
                    break
                raise
            for fd in readable:
                self._receive(self._by_fd[fd])
        self._elapsed_us = clock.now_us() - start
        self._observe_pending(None)
        return self.stats()

    def _observe_pending(self, until_us: int | None) -> None:
        """Parse queued copies until `until_us` (None: all of them).

        Parsing (tens of µs per frame in pymavlink) is done in the slack between deliveries
        so that it never delays one; past `MAX_PENDING_OBSERVE` copies it is done anyway, so
        a flood costs delivery accuracy rather than unbounded memory.
        """
        pending = self._pending
        clock = self.clock
        while pending and (until_us is None or len(pending) > MAX_PENDING_OBSERVE
                           or clock.now_us() < until_us):
            observer, data = pending.popleft()
            observer.observe(data)

    def _receive(self, d: _Direction) -> None:
        """Drain up to `MAX_READ_BURST` datagrams from `d.src` into the model."""
        for _ in range(MAX_READ_BURST):
            try:
                data = d.src.read_datagram()  # type: ignore[attr-defined]
            except OSError:
                d.stats.read_errors += 1
                break
            if data is None:
                break
            self._admit(d, data, self.clock.now_us())
            if self.observe:
                self._pending.append((d.mav_in, data))

    def _admit(self, d: _Direction, data: bytes, now: int) -> None:
        """Give one received datagram to the link model and queue its deliveries."""
        s = d.stats
        s.datagrams_in += 1
        s.bytes_in += len(data)
        if s.in_flight >= self.max_in_flight:
            s.overflow += 1
            return
        times = d.link.send(now, len(data))
        if not times:
            s.lost += 1
            return
        latency = times[0] - now
        s.model_latency_sum_us += latency
        s.model_latency_max_us = max(s.model_latency_max_us, latency)
        s.duplicated += len(times) - 1
        for t in times:
            self._counter += 1
            heapq.heappush(self._heap, (t, self._counter, d, data))
            s.in_flight += 1

    def _release(self) -> None:
        """Write every datagram that is due now (their copies are queued for parsing)."""
        clock = self.clock
        heap = self._heap
        now = clock.now_us()
        while heap and heap[0][0] <= now:
            due, _, d, data = heapq.heappop(heap)
            s = d.stats
            s.in_flight -= 1
            late = now - due
            s.late_count += 1
            s.late_sum_us += late
            s.late_max_us = max(s.late_max_us, late)
            s.recent_late_us.append(late)
            if late > 1000:
                s.late_over_1ms += 1
            if not data:
                s.empty_datagrams += 1
            else:
                before = getattr(d.dst, "dropped_writes", 0)
                try:
                    d.dst.write(data)
                except OSError:
                    s.write_errors += 1
                else:
                    if getattr(d.dst, "dropped_writes", 0) > before:
                        s.write_drops += 1
                    else:
                        s.datagrams_out += 1
                        s.bytes_out += len(data)
                        if self.observe:
                            self._pending.append((d.mav_out, data))
            now = clock.now_us()

    # -- reporting -----------------------------------------------------------------------

    def stats(self) -> dict[str, Any]:
        """Everything counted so far, JSON-ready."""
        out: dict[str, Any] = {
            "a": self.a.name,
            "b": self.b.name,
            "seed": self.seed,
            "half_duplex": self.half_duplex,
            "elapsed_s": self._elapsed_us / US_PER_S,
        }
        for d in (self.up, self.down):
            entry = d.stats.to_dict()
            entry["config"] = dataclasses.asdict(d.link.config)
            entry["link"] = dataclasses.asdict(d.link.stats)
            entry["transport_refused"] = getattr(d.dst, "refused", 0)
            if self.observe:
                entry["mavlink_in"] = d.mav_in.stats()
                entry["mavlink_out"] = d.mav_out.stats()
            out[d.name] = entry
        return out

    def summary_line(self) -> str:
        """One line: per direction datagrams in→out, bytes, model loss/dup, queue, errors."""
        parts = []
        for d in (self.up, self.down):
            s = d.stats
            ep = d.mav_in.endpoint
            mav = f"msg {ep.messages_rx} bad {ep.bad_frames} " if self.observe else ""
            parts.append(
                f"{d.name} {s.datagrams_in}->{s.datagrams_out} dg {s.bytes_in / 1000:.1f} kB "
                f"{mav}lost {s.lost} dup {s.duplicated} q {s.in_flight} "
                f"late max {s.late_max_us / 1000:.2f} ms")
        return f"[{self._elapsed_us / US_PER_S:7.1f} s] " + " | ".join(parts)

    def _report(self) -> None:
        if self.out is not None:
            print(self.summary_line(), file=self.out, flush=True)

    def banner(self) -> str:
        """What is connected to what, with the real addresses (port 0 resolved)."""
        def where(t: Transport) -> str:
            addr = getattr(t, "local_address", None)
            return f"{t.name} (local {addr[0]}:{addr[1]})" if addr else t.name

        return (f"{PROG}: A {where(self.a)} <-> B {where(self.b)}; "
                f"up A->B: {describe(self.up.link.config)}; "
                f"down B->A: {describe(self.down.link.config)}"
                + ("; half duplex" if self.half_duplex else ""))


# --------------------------------------------------------------------------------------------
# Command line


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Proxy UDP MAVLink between two endpoints through the link model "
                    "(A->B = up, B->A = down).",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--a", required=True, metavar="CONN",
                   help="side A, e.g. udpin:127.0.0.1:14560 (the GCS sends here)")
    p.add_argument("--b", required=True, metavar="CONN",
                   help="side B, e.g. udpout:127.0.0.1:14561 (the vehicle listens there)")
    p.add_argument("--preset", default="ideal", choices=sorted(PRESETS),
                   help="base link model of both directions")
    p.add_argument("--config", metavar="FILE.toml",
                   help="TOML with [up] and [down] LinkConfig tables overriding the preset")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="up|down.KEY=VALUE", help="override one LinkConfig key (repeatable)")
    p.add_argument("--half-duplex", action="store_true",
                   help="both directions share one channel (bytes queue behind each other)")
    p.add_argument("--seed", type=int, default=0, help="seed of the link models")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--max-in-flight", type=int, default=DEFAULT_MAX_IN_FLIGHT, metavar="N",
                   help="datagrams waiting per direction beyond which new ones are dropped "
                        "(memory guard; the model's FIFO is unbounded)")
    p.add_argument("--no-parse", action="store_true",
                   help="do not parse the datagrams as MAVLink (no message counts; for rates "
                        "above a few thousand datagrams/s)")
    p.add_argument("--stats-json", metavar="FILE", help="write the statistics here at exit")
    p.add_argument("--quiet", action="store_true", help="no banner or per-second summary")
    return p


def build_emulator(argv: list[str] | None = None, out: TextIO | None = None
                   ) -> tuple[LinkEmulator, argparse.Namespace]:
    """Parse arguments and open the transports (raises ConfigError/ValueError/OSError).

    argparse itself exits with status 2 on malformed flags.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration must be > 0, got {args.duration}")
    if args.max_in_flight < 1:
        parser.error(f"--max-in-flight must be ≥ 1, got {args.max_in_flight}")
    cfgs = link_configs(args.preset, args.config, args.overrides)
    a = open_datagram_transport(args.a, "--a")
    try:
        b = open_datagram_transport(args.b, "--b")
    except BaseException:
        a.close()
        raise
    emu = LinkEmulator(a, b, cfgs["up"], cfgs["down"], seed=args.seed,
                       half_duplex=args.half_duplex, max_in_flight=args.max_in_flight,
                       out=None if args.quiet else out, observe=not args.no_parse)
    return emu, args


def main(argv: list[str] | None = None) -> int:
    """Console entry point: 0 after `--duration`, 130/143 after SIGINT/SIGTERM (statistics
    written, with "ended": "interrupted"), 2 on bad arguments/config (a port in use or an
    unknown host included), 1 on other OS errors."""
    try:
        emu, args = build_emulator(argv, out=sys.stdout)
    except ConfigError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"{PROG}: cannot open transport: {e}", file=sys.stderr)
        return 1
    stop = StopRequest()
    stop.on_stop(emu.stop)
    stop.install()
    try:
        if emu.out is not None:
            print(emu.banner(), file=emu.out, flush=True)
        stats = emu.run(args.duration)
    finally:
        stop.restore()
        emu.close()
    stats = {"ended": "interrupted" if stop.requested else "completed",
             **({"interrupted_by": stop.reason} if stop.requested else {}), **stats}
    if emu.out is not None:
        print(emu.summary_line(), file=emu.out, flush=True)
    if args.stats_json:
        path = Path(args.stats_json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(stats, indent=2) + "\n")
    if stop.requested:
        print(f"{PROG}: interrupted ({stop.reason})", file=sys.stderr, flush=True)
    return stop.exit_status


if __name__ == "__main__":
    sys.exit(main())
