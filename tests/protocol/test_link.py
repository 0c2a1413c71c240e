"""The link model: serialisation at a baud rate (FIFO), shared channels, loss, jitter, seeds."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from protocol.link import PRESETS, Channel, Link, LinkConfig


@pytest.mark.parametrize("baud", [9600, 57_600, 115_200, 500_000, 1_000_000])
@pytest.mark.parametrize("bits", [8, 10])
@pytest.mark.parametrize("overhead", [0, 6])
def test_serialisation_time_is_ceil_of_bits_over_baud(baud: int, bits: int,
                                                      overhead: int) -> None:
    cfg = LinkConfig(baud=baud, bits_per_byte=bits, overhead_bytes=overhead)
    for n in (0, 1, 2, 7, 8, 26, 96, 255, 1_000, 11_520):
        exact = Fraction((n + overhead) * bits * 1_000_000, baud)
        assert cfg.serialisation_us(n) == math.ceil(exact), (n, baud, bits, overhead)


def test_serialisation_examples_of_the_system() -> None:
    # The 26-byte IMU frame at 115 200 baud 8N1: 2.257 ms on the wire.
    assert LinkConfig(baud=115_200, bits_per_byte=10).serialisation_us(26) == 2_257
    # One byte at 9600 8N1 is 1041.67 µs → 1042.
    assert LinkConfig(baud=9600, bits_per_byte=10).serialisation_us(1) == 1_042
    # baud 0 = serialisation not modelled.
    assert LinkConfig().serialisation_us(10_000) == 0


def test_delivery_is_send_plus_serialisation_plus_propagation() -> None:
    link = Link("imu", LinkConfig(baud=115_200, bits_per_byte=10, propagation_us=100))
    assert link.send(1_000, 26) == [1_000 + 2_257 + 100]
    # The line is idle again 20 ms later: no queueing.
    assert link.send(21_000, 26) == [21_000 + 2_257 + 100]
    assert list(link.latencies_us()) == [2_357, 2_357]


def test_fifo_queueing_under_overload_delivers_back_to_back() -> None:
    cfg = LinkConfig(baud=9600, bits_per_byte=10, propagation_us=5_000)
    link = Link("modem", cfg)
    ser = cfg.serialisation_us(10)
    times = []
    for k in range(1_000):  # 10 bytes every 1 ms: ten times what 9600 baud can carry
        (t,) = link.send(k * 1_000, 10)
        times.append(t)
    times = np.asarray(times)
    assert times[0] == ser + 5_000
    np.testing.assert_array_equal(np.diff(times), ser)  # back to back, in order
    rec = link.records
    for a, b in zip(rec, rec[1:], strict=False):
        assert b.tx_start_us == a.tx_end_us  # each message waits for the previous bytes
    span_s = (rec[-1].tx_end_us - rec[0].tx_start_us) / 1e6
    throughput = link.stats.bytes / span_s
    assert throughput == pytest.approx(9600 / 10, rel=1e-3)
    # Latency grows linearly: the queue builds up.
    lat = link.latencies_us()
    assert lat[-1] - lat[0] == 999 * (ser - 1_000)


def test_shared_channel_delays_the_other_direction() -> None:
    cfg = LinkConfig(baud=500_000, bits_per_byte=8, propagation_us=0)
    bus = Channel()
    a_to_b = Link("a_to_b", cfg, channel=bus)
    b_to_a = Link("b_to_a", cfg, channel=bus)
    ser100 = cfg.serialisation_us(100)  # 1600 µs
    ser10 = cfg.serialisation_us(10)  # 160 µs
    assert a_to_b.send(0, 100) == [ser100]
    # B talks while A's bytes are still on the medium: it must wait for them.
    assert b_to_a.send(10, 10) == [ser100 + ser10]
    assert b_to_a.records[0].tx_start_us == ser100
    # Separate channels (full duplex) do not interfere.
    a2 = Link("a2", cfg)
    b2 = Link("b2", cfg)
    a2.send(0, 100)
    assert b2.send(10, 10) == [10 + ser10]


def test_a_lost_message_still_occupies_the_wire() -> None:
    cfg = LinkConfig(baud=9600, bits_per_byte=10, loss="bernoulli", loss_probability=1.0)
    bus = Channel()
    lossy = Link("lossy", cfg, channel=bus)
    other = Link("other", LinkConfig(baud=9600, bits_per_byte=10), channel=bus)
    assert lossy.send(0, 10) == []
    assert lossy.stats.lost == 1
    assert other.send(0, 1) == [cfg.serialisation_us(10) + cfg.serialisation_us(1)]


def test_bernoulli_loss_rate_within_three_sigma() -> None:
    p, n = 0.1, 20_000
    link = Link("radio", LinkConfig(loss="bernoulli", loss_probability=p), seed=3)
    lost = sum(1 for k in range(n) if not link.send(k * 100, 20))
    assert link.stats.lost == lost
    assert link.stats.delivered == n - lost
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(lost - n * p) < 3 * sigma


def _runs(mask: np.ndarray) -> np.ndarray:
    """Lengths of runs of True in a boolean array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]


@pytest.mark.parametrize("p_gb, p_bg, loss_bad", [(0.02, 0.25, 1.0), (0.05, 0.1, 1.0),
                                                   (0.02, 0.25, 0.5)])
def test_gilbert_elliott_mean_loss_and_burst_length(p_gb: float, p_bg: float,
                                                   loss_bad: float) -> None:
    n = 100_000
    cfg = LinkConfig(loss="gilbert_elliott", ge_p_good_to_bad=p_gb, ge_p_bad_to_good=p_bg,
                     ge_loss_good=0.0, ge_loss_bad=loss_bad)
    link = Link("modem", cfg, seed=11, keep_records=False)
    lost = np.array([not link.send(k * 100, 20) for k in range(n)])
    mean_loss = p_gb / (p_gb + p_bg) * loss_bad
    assert lost.mean() == pytest.approx(mean_loss, rel=0.10)
    if loss_bad == 1.0:
        # Every message of a bad sojourn is lost and no good one is: bursts are sojourns,
        # geometric with mean 1/p_bg — the burstiness independent loss lacks.
        bursts = _runs(lost)
        assert bursts.mean() == pytest.approx(1 / p_bg, rel=0.10)


def test_independent_loss_has_short_bursts() -> None:
    """The contrast case: at the same mean loss, Bernoulli bursts average 1/(1 − p)."""
    p = 0.02 / 0.27
    link = Link("b", LinkConfig(loss="bernoulli", loss_probability=p), seed=5,
                keep_records=False)
    lost = np.array([not link.send(k, 1) for k in range(50_000)])
    assert _runs(lost).mean() == pytest.approx(1 / (1 - p), rel=0.05)


@pytest.mark.parametrize("kind, extra", [
    ("normal", {"jitter_mean_us": 3_000.0, "jitter_std_us": 5_000.0}),
    ("lognormal", {"jitter_mean_us": 4_000.0, "jitter_std_us": 6_000.0}),
    ("empirical", {"jitter_table_us": (0.0, 100.0, 20_000.0, 50_000.0)}),
])
def test_jitter_never_reorders_when_in_order(kind: str, extra: dict) -> None:
    cfg = LinkConfig(baud=57_600, propagation_us=1_000, jitter=kind, **extra)
    link = Link("sik", cfg, seed=2)
    times = [t for k in range(5_000) for t in link.send(k * 500, 8)]
    assert len(times) == 5_000
    assert np.all(np.diff(times) >= 0)
    # The jitter is really there: latencies spread over milliseconds.
    assert np.ptp(link.latencies_us()) > 5_000
    # And without in_order the same jitter does reorder (so the check above means something).
    free = Link("sik", LinkConfig(baud=57_600, propagation_us=1_000, jitter=kind,
                                  in_order=False, **extra), seed=2)
    free_times = [t for k in range(5_000) for t in free.send(k * 500, 8)]
    assert np.any(np.diff(free_times) < 0)


def test_lognormal_jitter_has_the_configured_mean_and_std() -> None:
    cfg = LinkConfig(jitter="lognormal", jitter_mean_us=4_000, jitter_std_us=3_000,
                     in_order=False)
    link = Link("j", cfg, seed=9)
    lat = np.array([link.send(k * 100_000, 0)[0] - k * 100_000 for k in range(20_000)])
    assert lat.mean() == pytest.approx(4_000, rel=0.03)
    assert lat.std() == pytest.approx(3_000, rel=0.05)
    assert lat.min() >= 0


def _schedule(seed: int) -> list[list[int]]:
    cfg = LinkConfig(baud=57_600, propagation_us=10_000, jitter="lognormal",
                     jitter_mean_us=4_000, jitter_std_us=3_000, loss="gilbert_elliott",
                     ge_p_good_to_bad=0.05, ge_p_bad_to_good=0.3, duplicate_probability=0.01)
    link = Link("sik", cfg, seed=seed)
    return [link.send(k * 20_000, 40) for k in range(2_000)]


def test_same_seed_same_deliveries_different_seed_different() -> None:
    a, b, c = _schedule(7), _schedule(7), _schedule(8)
    assert a == b
    assert a != c
    assert any(len(x) == 0 for x in a) and any(len(x) == 2 for x in a)


def test_links_with_the_same_seed_but_different_names_are_independent() -> None:
    cfg = LinkConfig(loss="bernoulli", loss_probability=0.5)
    x, y = Link("up", cfg, seed=1), Link("down", cfg, seed=1)
    assert [x.send(k, 1) for k in range(200)] != [y.send(k, 1) for k in range(200)]


def test_duplicates_arrive_after_the_original() -> None:
    cfg = LinkConfig(baud=9600, duplicate_probability=1.0)
    link = Link("d", cfg)
    first, dup = link.send(0, 10)
    assert dup > first
    assert link.stats.duplicated == 1 and link.stats.delivered == 1


@pytest.mark.parametrize("kwargs", [
    {"baud": -1.0},
    {"baud": -9600.0},
    {"bits_per_byte": 0.0},
    {"propagation_us": -5},
    {"loss_probability": 1.5},
    {"loss_probability": -0.1},
    {"ge_p_good_to_bad": 1.01},
    {"ge_p_bad_to_good": -0.5},
    {"ge_loss_bad": 2.0},
    {"duplicate_probability": 1.2},
    {"reorder_probability": 7.0},
    {"jitter": "gaussian"},
    {"jitter": "empirical"},  # without a table
    {"loss": "burst"},
    {"baud": 9600.0, "overhead_bytes": -100},  # would deliver before the send
    {"jitter": "normal", "jitter_std_us": -5.0},  # would raise inside send(), mid-session
], ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()))
def test_invalid_configs_raise_value_error(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        LinkConfig(**kwargs)


def test_presets_are_valid_and_model_their_wires() -> None:
    assert PRESETS["ideal"].serialisation_us(1_000) == 0
    assert PRESETS["modem9600"].serialisation_us(1) == 1_042
    assert PRESETS["sik57600"].jitter == "lognormal"
