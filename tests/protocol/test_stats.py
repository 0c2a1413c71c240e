"""The bounded-memory statistics give the figures the raw samples would (protocol/stats.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.stats import (
    FoldingFloats,
    FoldingRows,
    HoverAccumulator,
    IntHistogram,
    LineFit,
    decode_log_bins,
    encode_log_bins,
)
from tools.hover_figures import hover_figures, hover_note


@pytest.mark.parametrize("seed", range(20))
def test_histogram_percentiles_mean_max_are_numpys(seed) -> None:
    rng = np.random.default_rng(seed)
    a = rng.integers(-50, 500, size=int(rng.integers(1, 3000)))
    h = IntHistogram()
    for chunk in np.array_split(a, 3):
        h.add(chunk)
    for q in (0, 1, 37.3, 50, 99, 100):
        assert h.percentile(q) == pytest.approx(np.percentile(a, q), abs=1e-9)
    assert h.n == a.size and h.max == a.max() and h.mean() == pytest.approx(a.mean())
    np.testing.assert_array_equal(h.samples(), np.sort(a))


def test_line_fit_is_the_least_squares_slope_in_exact_arithmetic() -> None:
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.integers(19_990, 20_010, size=50_001)) + 10**12  # big stamps
    f = LineFit()
    f.add(y[:20_000])
    g = f.merged(y[20_000:])
    k = np.arange(len(y), dtype=float)
    assert g.slope() == pytest.approx(np.polyfit(k, (y - y[0]).astype(float), 1)[0], rel=1e-12)
    exact = LineFit()
    exact.add(3_000 + 20_000 * np.arange(10_000))
    assert exact.slope() == 20_000.0  # exactly, not nearly


def test_folding_rows_and_floats_cover_every_entry() -> None:
    rows = FoldingRows(lambda a: [a[:, 1] - a[:, 0]], keep=10)
    floats = FoldingFloats(keep=10)
    for i in range(105):
        rows.append((i * 100, i * 100 + i % 7))
        floats.append(i * 1e-3)
    assert rows.count == 105 and len(rows) < 20 and rows.folded is not None
    (h,) = rows.histograms()
    np.testing.assert_array_equal(h.samples(), np.sort([i % 7 for i in range(105)]))
    ref = np.arange(105) * 1e-3
    f = floats.figures()
    assert f["n"] == 105 and f["max"] == ref.max()
    assert f["rms"] == pytest.approx(math.sqrt(np.mean(ref**2)), rel=1e-12)
    assert f["p99"] == pytest.approx(np.percentile(ref, 99), rel=1e-3)  # 0.1 % bins


def test_hover_accumulator_matches_the_array_figures() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(3000) / 100.0
    pos = np.array([0.0, 1.4, 0.6]) + 0.2 * np.exp(-t / 3)[:, None] * rng.normal(
        size=(3000, 3)) + 0.003 * rng.normal(size=(3000, 3))
    euler = 0.05 * rng.normal(size=(3000, 3))
    acc = HoverAccumulator((0.0, 1.4, 0.6), 10.0, 0.05)
    for i in range(3000):
        acc.add(float(t[i]), pos[i], euler[i, 1], euler[i, 2])
    got, want = acc.figures(), hover_figures(t, pos, euler, (0.0, 1.4, 0.6), 10.0, 0.05)
    assert got["settle_time_s"] == want["settle_time_s"]
    for k in ("rms_xy_m", "rms_z_m", "max_tilt_deg"):
        assert got[k] == pytest.approx(want[k], rel=1e-12), k
    assert got["final_position_m"] == want["final_position_m"]
    for k in ("rms_from_s", "settle_window_s", "settle_tolerance_m"):
        assert got[k] == want[k], k
    # Shorter than the settle window: the rms is over the whole flight, and says so.
    short = HoverAccumulator((0.0, 1.4, 0.6), 10.0, 0.05)
    for i in range(300):
        short.add(float(t[i]), pos[i], euler[i, 1], euler[i, 2])
    f = short.figures()
    assert f["rms_from_s"] == 0.0 and f == hover_figures(t[:300], pos[:300], euler[:300],
                                                          (0.0, 1.4, 0.6), 10.0, 0.05) | {
        k: f[k] for k in ("rms_xy_m", "rms_z_m", "max_tilt_deg")}
    assert "shorter than the 10 s settle window" in hover_note(f)
    assert hover_note(got) == ""


def test_log_bins_keep_0_1_percent_over_any_range_in_few_bins() -> None:
    rng = np.random.default_rng(9)
    a = np.concatenate([10.0 ** rng.uniform(-9, 9, 20_000), -10.0 ** rng.uniform(-3, 3, 100),
                        [0.0]])
    back = decode_log_bins(encode_log_bins(a))
    np.testing.assert_allclose(back, a, rtol=2.0**-10, atol=0)
    # An hour of host CPU times (1 µs … 50 ms, in ns) fits in a bounded set of bins.
    cpu = rng.lognormal(np.log(20_000), 1.5, 200_000).astype(np.int64)
    h = IntHistogram()
    h.add(encode_log_bins(cpu))
    assert h.values.size < 20 * 1024
    assert h.percentile(99, decode_log_bins) == pytest.approx(np.percentile(cpu, 99), rel=2e-3)
