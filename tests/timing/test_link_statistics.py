"""The link model delivers what it is configured to deliver, statistically.

On `SimClock` (the `Link` model driven directly, sends spaced so nothing queues): the delays
added on top of serialisation and propagation follow the configured normal, lognormal or
empirical jitter distribution (Kolmogorov–Smirnov), Gilbert–Elliott loss gives the configured
mean loss and mean burst length, and an overloaded serial line delivers at exactly baud /
bits-per-byte bytes per second, every message at its FIFO-predicted time.

On `WallClock`: real UDP datagrams on 127.0.0.1 through the standalone link emulator
(`tools/link_emulator.py`, its own process) arrive with the configured lognormal jitter, once the
host's own loopback and wake-up delay — measured on the emulator's jitter-free return
direction — is taken off; and a flood through it leaves at the modelled baud rate.
"""

from __future__ import annotations

import json
import math
import re
import select
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from protocol.link import Link, LinkConfig

REPO = Path(__file__).resolve().parents[2]


def ser_us(nbytes: int, bits: int, baud: int) -> int:
    """ceil(bytes · bits / baud) in whole µs (exact integer arithmetic)."""
    return -(-nbytes * bits * 1_000_000 // baud)


def lognormal(mean: float, std: float):
    """The scipy lognormal with the given mean and standard deviation of the delay itself."""
    sigma = math.sqrt(math.log(1 + (std / mean) ** 2))
    return stats.lognorm(s=sigma, scale=mean / math.sqrt(1 + (std / mean) ** 2))


def added_delay_us(cfg: LinkConfig, n: int, seed: int, spacing_us: int = 1_000_000
                   ) -> np.ndarray:
    """Send `n` messages of varying length `spacing_us` apart (no queueing, no reordering
    clamp); return each latency minus its own serialisation and the propagation."""
    link = Link("jitter", cfg, seed=seed)
    sizes = np.random.default_rng(seed).integers(8, 64, n)
    out = np.empty(n)
    for k, nb in enumerate(sizes):
        t = k * spacing_us
        (deliver,) = link.send(t, int(nb))
        out[k] = deliver - t - ser_us(int(nb), 10, 57_600) - cfg.propagation_us
    return out


# -- jitter on SimClock ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", [1, 2])
def test_normal_jitter_follows_the_configured_normal(seed: int) -> None:
    cfg = LinkConfig(baud=57_600, propagation_us=5_000, jitter="normal",
                     jitter_mean_us=10_000.0, jitter_std_us=2_000.0)
    d = added_delay_us(cfg, 20_000, seed)
    ks = stats.kstest(d, stats.norm(10_000, 2_000).cdf)
    print(f"\nnormal 10±2 ms: mean {d.mean():.1f} µs, std {d.std():.1f} µs, "
          f"KS D {ks.statistic:.4f} p {ks.pvalue:.3f}")
    assert ks.pvalue > 0.01
    # The test has the power to see a 5 % wrong width or a 100 µs wrong mean.
    assert stats.kstest(d, stats.norm(10_000, 2_100).cdf).pvalue < 1e-3
    assert stats.kstest(d, stats.norm(10_100, 2_000).cdf).pvalue < 1e-3


@pytest.mark.parametrize("mean, std", [(20_000.0, 10_000.0), (4_000.0, 3_000.0)])
def test_lognormal_jitter_follows_the_configured_lognormal(mean: float, std: float) -> None:
    cfg = LinkConfig(baud=57_600, propagation_us=10_000, jitter="lognormal",
                     jitter_mean_us=mean, jitter_std_us=std)
    d = added_delay_us(cfg, 20_000, seed=3)
    ks = stats.kstest(d, lognormal(mean, std).cdf)
    print(f"\nlognormal {mean / 1e3:g}±{std / 1e3:g} ms: mean {d.mean():.1f} µs, "
          f"std {d.std():.1f} µs, KS D {ks.statistic:.4f} p {ks.pvalue:.3f}")
    assert ks.pvalue > 0.01
    assert d.mean() == pytest.approx(mean, rel=0.03)
    assert d.std() == pytest.approx(std, rel=0.06)
    # A gamma delay of the same mean and std is told apart: the shape is checked, not only
    # the first two moments.
    k = (mean / std) ** 2
    assert stats.kstest(d, stats.gamma(k, scale=mean / k).cdf).pvalue < 1e-3


def test_empirical_jitter_draws_uniformly_from_its_table() -> None:
    rng = np.random.default_rng(5)
    # A measured-looking table: mostly 2–6 ms, a tail of radio retries at 20–60 ms.
    table = np.round(np.concatenate([rng.uniform(2_000, 6_000, 400),
                                     rng.uniform(20_000, 60_000, 100)]))
    cfg = LinkConfig(baud=57_600, propagation_us=3_000, jitter="empirical",
                     jitter_table_us=tuple(float(x) for x in table))
    d = added_delay_us(cfg, 50_000, seed=4)
    # KS distance between the delays' ECDF and the table's own: both are step functions
    # jumping at the table's values, so the sup is taken there (scipy's `kstest` assumes a
    # continuous law and counts ties as a gap). The continuous law's p-value is
    # conservative for a discrete one.
    values, index = np.unique(table, return_inverse=True)
    weights = np.bincount(index) / len(table)
    ecdf = np.searchsorted(np.sort(d), values, side="right") / len(d)
    ks_d = float(np.max(np.abs(ecdf - np.cumsum(weights))))
    ks_p = float(stats.kstwo.sf(ks_d, len(d)))
    # Each entry equally likely: the counts per table entry are multinomial (χ²).
    counts = np.array([np.count_nonzero(d == v) for v in values])
    assert counts.sum() == len(d)  # every delay is a table entry, to the µs
    chi = stats.chisquare(counts, weights * len(d))
    print(f"\nempirical table of {len(table)}: KS D {ks_d:.4f} p {ks_p:.3f}, "
          f"χ² p {chi.pvalue:.3f}, tail share {np.mean(d >= 20_000):.4f} (table 0.2)")
    assert ks_p > 0.01 and chi.pvalue > 0.001
    assert np.mean(d >= 20_000) == pytest.approx(0.2, abs=0.01)


# -- loss -----------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> np.ndarray:
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]


@pytest.mark.parametrize("p_gb, p_bg, seed", [(0.02, 0.25, 1), (0.01, 0.1, 2),
                                              (0.05, 0.5, 3)])
def test_gilbert_elliott_gives_the_configured_mean_loss_and_burst_length(
        p_gb: float, p_bg: float, seed: int) -> None:
    n = 300_000
    cfg = LinkConfig(baud=57_600, loss="gilbert_elliott", ge_p_good_to_bad=p_gb,
                     ge_p_bad_to_good=p_bg, ge_loss_good=0.0, ge_loss_bad=1.0)
    link = Link("ge", cfg, seed=seed, keep_records=False)
    lost = np.array([not link.send(k * 10_000, 20) for k in range(n)])
    bursts = _runs(lost)
    mean_loss = p_gb / (p_gb + p_bg)  # stationary share of the bad state
    print(f"\nGE p_gb {p_gb} p_bg {p_bg}: loss {lost.mean():.5f} (model {mean_loss:.5f}), "
          f"mean burst {bursts.mean():.3f} (model {1 / p_bg:.3f}), {len(bursts)} bursts")
    assert link.stats.lost == lost.sum() and link.stats.sent == n
    assert lost.mean() == pytest.approx(mean_loss, rel=0.05)
    assert bursts.mean() == pytest.approx(1 / p_bg, rel=0.05)
    # Sojourns in the bad state are geometric: a burst of one has probability p_bg.
    assert np.mean(bursts == 1) == pytest.approx(p_bg, rel=0.08)


def test_gilbert_elliott_with_lossy_good_and_leaky_bad_states() -> None:
    cfg = LinkConfig(loss="gilbert_elliott", ge_p_good_to_bad=0.03, ge_p_bad_to_good=0.2,
                     ge_loss_good=0.01, ge_loss_bad=0.6)
    link = Link("ge", cfg, seed=9, keep_records=False)
    n = 300_000
    lost = np.array([not link.send(k * 10_000, 20) for k in range(n)])
    pi_bad = 0.03 / 0.23
    model = (1 - pi_bad) * 0.01 + pi_bad * 0.6
    print(f"\nGE lossy states: loss {lost.mean():.5f} (model {model:.5f})")
    assert lost.mean() == pytest.approx(model, rel=0.05)


# -- serialisation under overload -----------------------------------------------------------
def test_overloaded_serial_line_runs_at_exactly_the_baud_rate_in_fifo_order() -> None:
    """9600-baud 8N1 radio, 20–80-byte messages every 30 ms (≈ 1.7× what it can carry)."""
    baud, bits, prop = 9_600, 10, 5_000
    link = Link("modem9600", LinkConfig(baud=baud, bits_per_byte=bits, propagation_us=prop))
    rng = np.random.default_rng(6)
    sizes = rng.integers(20, 81, 3_000)
    sends = np.arange(len(sizes)) * 30_000
    delivered = np.array([link.send(int(t), int(nb))[0] for t, nb in zip(sends, sizes,
                                                                          strict=True)])
    # FIFO prediction, message by message.
    busy = 0
    for t, nb, got in zip(sends, sizes, delivered, strict=True):
        start = max(int(t), busy)
        busy = start + ser_us(int(nb), bits, baud)
        assert got == busy + prop
    # The wire never idles once the queue has built up: throughput = baud / bits per byte.
    throughput = sizes[1:].sum() / ((delivered[-1] - delivered[0]) / 1e6)
    nominal = baud / bits
    print(f"\n9600 baud overload: {throughput:.3f} B/s (nominal {nominal:.0f}), "
          f"last message queued {(delivered[-1] - sends[-1]) / 1e6:.1f} s")
    assert throughput == pytest.approx(nominal, rel=1e-3)
    assert delivered[-1] - sends[-1] > 60e6  # the queue really grew (a minute behind)


# -- WallClock: real UDP through the link emulator ------------------------------------------
UP = ["--set", "up.baud=115200.0", "--set", "up.propagation_us=5000",
      "--set", "up.jitter=\"lognormal\"", "--set", "up.jitter_mean_us=20000.0",
      "--set", "up.jitter_std_us=10000.0", "--set", "up.in_order=false"]
DOWN = ["--set", "down.baud=115200.0", "--set", "down.propagation_us=5000"]
N_SPACED = 1_200
SPACING_S = 0.003
N_FLOOD = 300
FLOOD_SPACING_S = 0.002
FLOOD_BYTES = 48


class Receiver(threading.Thread):
    """Stamps every datagram arriving on `sock` with the monotonic clock."""

    def __init__(self, sock: socket.socket) -> None:
        super().__init__(daemon=True)
        self.sock = sock
        self.got: list[tuple[int, bytes, tuple]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            if select.select([self.sock], [], [], 0.05)[0]:
                data, addr = self.sock.recvfrom(65535)
                self.got.append((time.monotonic_ns(), data, addr))

    def wait_for(self, tag: bytes, n: int, timeout_s: float) -> list[tuple[int, bytes, tuple]]:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            hits = [g for g in list(self.got) if g[1].startswith(tag)]
            if len(hits) >= n:
                return hits
            time.sleep(0.01)
        return [g for g in list(self.got) if g[1].startswith(tag)]


@pytest.fixture(scope="module")
def wall_measurement(tmp_path_factory):
    """One emulator process; spaced datagrams both ways, then a flood on the down direction."""
    out = tmp_path_factory.mktemp("emulator")
    sa = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the GCS side (A)
    sb = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the vehicle side (B)
    for s in (sa, sb):
        s.bind(("127.0.0.1", 0))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    stats_path = out / "stats.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tools.link_emulator", "--a", "udpin:127.0.0.1:0",
         "--b", f"udpout:127.0.0.1:{sb.getsockname()[1]}", "--no-parse", "--seed", "4",
         "--duration", "120", "--stats-json", str(stats_path), *UP, *DOWN],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ra, rb = Receiver(sa), Receiver(sb)
    try:
        banner = proc.stdout.readline()
        m = re.search(r"A udpin:\S+ \(local 127\.0\.0\.1:(\d+)\) <-> B udpout:\S+ "
                      r"\(local 127\.0\.0\.1:(\d+)\)", banner)
        assert m, f"no banner from the emulator: {banner!r} {proc.stderr.read()}"
        a_port, b_port = int(m.group(1)), int(m.group(2))
        ra.start()
        rb.start()
        # The emulator is up: a first datagram A→B makes A's peer known for the return way.
        sa.sendto(b"P", ("127.0.0.1", a_port))
        assert rb.wait_for(b"P", 1, 10.0), "the emulator forwarded nothing"
        up_sent, down_sent = {}, {}
        for k in range(N_SPACED):
            up = b"U" + struct.pack(">I", k) + bytes(11)  # 16 bytes
            down = b"D" + struct.pack(">I", k) + bytes(11)
            up_sent[up] = time.monotonic_ns()
            sa.sendto(up, ("127.0.0.1", a_port))
            down_sent[down] = time.monotonic_ns()
            sb.sendto(down, ("127.0.0.1", b_port))
            time.sleep(SPACING_S)
        ups = rb.wait_for(b"U", N_SPACED, 5.0)
        downs = ra.wait_for(b"D", N_SPACED, 5.0)
        # Twice what the line carries (a datagram every 2 ms, 4.2 ms each on the wire): the
        # model's queue grows, the OS socket buffers do not overflow.
        flood_sent = []
        for k in range(N_FLOOD):
            flood_sent.append(time.monotonic_ns())
            sb.sendto(b"F" + struct.pack(">I", k) + bytes(FLOOD_BYTES - 5),
                      ("127.0.0.1", b_port))
            time.sleep(FLOOD_SPACING_S)
        flood = ra.wait_for(b"F", N_FLOOD, 10.0)
    finally:
        ra.stop.set()
        rb.stop.set()
        proc.terminate()  # the emulator writes its statistics on SIGTERM
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
        ra.join(2)
        rb.join(2)
        sa.close()
        sb.close()
    up_lat = np.array([(t - up_sent[d]) / 1000 for t, d, _ in ups])
    down_lat = np.array([(t - down_sent[d]) / 1000 for t, d, _ in downs])
    flood_at = {struct.unpack(">I", d[1:5])[0]: t for t, d, _ in flood}
    emu = json.loads(stats_path.read_text()) if stats_path.exists() else {}
    return up_lat, down_lat, flood_sent, flood_at, emu


def test_udp_through_the_emulator_has_the_configured_lognormal_jitter(wall_measurement) -> None:
    up_lat, down_lat, _, _, emu = wall_measurement
    assert len(up_lat) == N_SPACED and len(down_lat) == N_SPACED  # nothing lost on loopback
    ser = ser_us(16, 10, 115_200)
    # The host's own share — loopback, select wake-ups, scheduling — measured on the
    # jitter-free direction, interleaved with the jittered one: there the model's delay is
    # exactly serialisation + propagation, so the rest is the host.
    host = down_lat - ser - 5_000
    measured = up_lat - ser - 5_000  # = modelled jitter + the host's share
    model = lognormal(20_000, 10_000)

    def with_host(dist):
        """CDF of the model's delay plus an independent draw of the measured host delay."""
        return lambda x: dist.cdf(np.asarray(x)[:, None] - host[None, :]).mean(axis=1)

    ks = stats.kstest(measured, with_host(model))
    jitter = measured - np.median(host)
    print(f"\nWallClock UDP via link-emulator ({N_SPACED} datagrams each way):"
          f"\n  host delay (jitter-free direction): p50 {np.median(host):.0f} µs, "
          f"p99 {np.percentile(host, 99):.0f} µs, max {host.max():.0f} µs, "
          f"min {host.min():.0f} µs"
          f"\n  jitter less the host's median: mean {jitter.mean():.0f} µs (model 20000), "
          f"std {jitter.std():.0f} µs (model 10000), median {np.median(jitter):.0f} µs "
          f"(model {model.median():.0f})"
          f"\n  KS against lognormal(20 ms, 10 ms) + host delay: D {ks.statistic:.4f} "
          f"p {ks.pvalue:.3g}")
    for d in ("up", "down"):
        e = emu.get(d, {})
        print(f"  emulator's own lateness ({d}): p50 {e.get('late_p50_us')} µs, "
              f"p99 {e.get('late_p99_us')} µs, max {e.get('late_max_us')} µs")
    # No datagram arrives before its modelled time (the host can only add delay).
    assert host.min() > -100
    assert np.median(host) < 3_000
    assert ks.pvalue > 1e-3
    # Means add under the convolution: what is left is the configured 20 ms.
    assert measured.mean() - host.mean() == pytest.approx(20_000, rel=0.06)
    # …and the same measurements are no normal delay of the same mean and std.
    assert stats.kstest(measured, with_host(stats.norm(20_000, 10_000))).pvalue < 1e-3


def test_udp_flood_through_the_emulator_leaves_at_the_baud_rate(wall_measurement) -> None:
    _, _, flood_sent, flood_at, emu = wall_measurement
    down = emu["down"]
    # Whatever the emulator took in, it delivered (the model loses nothing here), and we
    # received all of it; the OS may drop a datagram before the emulator on a stalled host.
    assert down["lost"] == 0 and down["overflow"] == 0
    assert down["datagrams_out"] == down["datagrams_in"] == N_SPACED + len(flood_at)
    assert len(flood_at) >= 0.95 * N_FLOOD
    ser = ser_us(FLOOD_BYTES, 10, 115_200)  # 4167 µs per datagram
    k = np.array(sorted(flood_at))
    t = np.array([flood_at[i] for i in k]) / 1000.0  # µs
    assert np.all(np.diff(t) > 0)  # FIFO: in the order sent
    i = np.arange(len(t))  # the line never idles: the i-th delivery is i datagrams later
    slope = stats.theilslopes(t, i).slope  # robust to a few late wake-ups
    throughput = FLOOD_BYTES / (slope / 1e6)
    nominal = 115_200 / 10
    # Each datagram at the FIFO-predicted time: first delivery + i · serialisation.
    resid = t - (t[0] + i * ser)
    err = np.abs(resid - np.median(resid))
    sent_span_ms = (flood_sent[-1] - flood_sent[0]) / 1e6
    print(f"\nWallClock flood: {len(t)} × {FLOOD_BYTES} B sent over {sent_span_ms:.0f} ms, "
          f"delivered over {(t[-1] - t[0]) / 1e3:.0f} ms at {throughput:.2f} B/s (nominal "
          f"{nominal:.0f}, {(throughput / nominal - 1) * 1e6:+.0f} ppm; whole-µs serialisation"
          f" gives {(FLOOD_BYTES / (ser / 1e6) / nominal - 1) * 1e6:+.0f}); deviation from "
          f"the FIFO schedule p50 {np.median(err):.0f} µs, p90 {np.percentile(err, 90):.0f} µs,"
          f" p99 {np.percentile(err, 99):.0f} µs, max {err.max():.0f} µs; emulator's own "
          f"lateness p50 {down['late_p50_us']} µs, p99 {down['late_p99_us']} µs")
    assert throughput == pytest.approx(nominal, rel=1e-3)
    # Typically on time to well under one serialisation time; a loaded host wakes the
    # emulator late now and then (its own lateness figures, printed above, show it).
    assert np.median(err) < 1_000 and np.percentile(err, 90) < 20_000
