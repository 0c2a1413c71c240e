"""A short soak: 5 simulated minutes in one process keep memory flat and rates exact.

The long version is `benchmarks/bench_soak.py` (one hour). Before the records were bounded
(`protocol/stats.py`), every scheduler release, wire message, truth row and fix stayed in memory:
~100 000 live Python blocks and ~9 MiB more per simulated minute in this session (~520 MiB per
simulated hour). Now raw records cover the last two minutes only and older ones are folded into
exact statistics, so from minute 2–3 on the process holds a steady state — and timing.json
still covers every release.
"""

from __future__ import annotations

import json

import pytest

from benchmarks.bench_soak import soak

DURATION_S = 300


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("soak")
    return soak(DURATION_S, source="ideal", memory="rss", sample_s=30.0, window_s=60.0,
                out=out), out


def _at(res, t: float, series: list[int]) -> float:
    return series[res.samples_t.index(t)]


def test_memory_is_flat_from_minute_3_to_minute_5(run) -> None:
    """Raw records cover the last 2 minutes: the process fills up to ~minute 2, then holds."""
    res, _ = run

    def growth(t0: float, t1: float) -> tuple[float, float]:
        blocks = _at(res, t1, res.samples_blocks) - _at(res, t0, res.samples_blocks)
        rss = (_at(res, t1, res.samples_rss) - _at(res, t0, res.samples_rss)) / 2**20
        return blocks, rss

    b15, r15 = growth(60.0, 300.0)
    b35, r35 = growth(180.0, 300.0)
    print(f"\nlive Python blocks / RSS: minute 1 → 5 {b15:+.0f} / {r15:+.2f} MiB, minute 3 → 5 "
          f"{b35:+.0f} / {r35:+.2f} MiB ({res.duration_s / res.wall_s:.1f}x real time)")
    # Unbounded records grew ~104 000 blocks and ~8.7 MiB per simulated minute here.
    assert b35 < 15_000 and r35 < 4.0  # RSS is noisy (allocator caching): ±1 MiB
    assert b15 < 100_000 and r15 < 12.0


def test_rates_are_exact_in_every_window_and_in_timing_json(run) -> None:
    res, out = run
    for w in res.windows:
        for name, (hz, ppm) in w["rates"].items():
            assert abs(ppm) < 1e-6, (w["t0"], name, hz)  # 0 but for 1/55 ms in floats
    s = res.summary
    assert s["rates_hz"]["physics"] == 1000.0 and s["rates_hz"]["imu"] == 50.0
    assert s["rates_hz"]["attitude_loop"] == 50.0
    assert s["rates_hz"]["lateral_loop"] == pytest.approx(1e6 / 55_000, abs=1e-9)
    timing = json.loads((out / "timing.json").read_text())
    sched = res.session.sched
    physics = sched.tasks["physics"].records
    assert physics.folded is not None and physics.folded_n > 0  # the long-session path ran
    assert res.session.vehicle.links["imu_serial"].folded_records > 0
    for name, t in timing["tasks"].items():
        assert t["releases"] == len(sched.tasks[name].records), name
        if t["kind"] == "periodic":
            assert abs(t["rate_error_ppm"]) < 1e-6, name
            assert t["release_error_us"]["max"] == 0, name
    assert timing["tasks"]["physics"]["releases"] == DURATION_S * 1000
    imu = timing["links"]["imu_serial"]
    assert imu["latency_ms"]["p50"] == imu["latency_ms"]["max"] == pytest.approx(2.357)
