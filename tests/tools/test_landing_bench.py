"""The chapter-4 bench in miniature: deterministic, exact without noise, the seed's sensitivities.

The full bench is `benchmarks/bench_landing_estimators.py` (50 trials per point); these runs use
a few trials so the suite stays fast.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tools.landing_bench import (
    AXES,
    GENERIC_T,
    GENERIC_W,
    METRICS,
    BenchConfig,
    markdown_tables,
    mean_of_trials,
    run_bench,
    verdict_text,
)

ROOT = Path(__file__).resolve().parents[2]
SMALL = replace(BenchConfig(), trials=2, noise_levels_px=(0.5, 4.0), depth_z_max=(101.0, 400.0),
                cost_points=(8, 64), cost_repeats=3)


def test_same_seed_same_figures_and_other_seed_differs():
    a = run_bench(SMALL, with_cost=False)
    b = run_bench(SMALL, with_cost=False)
    c = run_bench(replace(SMALL, seed=1), with_cost=False)
    assert a.noise == b.noise and a.axes == b.axes and a.depth == b.depth
    assert a.noise != c.noise


def test_all_estimators_exact_without_noise():
    rng = np.random.default_rng(0)
    for t in (GENERIC_T, AXES["z"]):
        row = mean_of_trials(rng, replace(SMALL, trials=3), t, GENERIC_W, 0.0)
        for k in METRICS:
            # 8-point R/T go through OpenCV's float32 internals: 1e-4 deg is its floor here
            assert row[k] < (1e-4 if k.startswith("eight") else 1e-6), (k, row[k])


def test_the_seeds_sensitivities_show_in_a_short_run():
    cfg = replace(BenchConfig(), trials=12)
    rng = np.random.default_rng(4)
    along_z = mean_of_trials(rng, cfg, AXES["z"], AXES["x"], 2.0)
    along_x = mean_of_trials(rng, cfg, AXES["x"], AXES["y"], 2.0)
    # planar: translation along the optical axis (= the plane normal) is the sensitive case
    assert along_z["planar_T_deg"] > 2 * along_x["planar_T_deg"]
    assert along_z["dplanar_V_deg"] > 2 * along_x["dplanar_V_deg"]
    # 8-point: coplanar-like points (no depth variation) break it, not the planar algorithm
    flat = mean_of_trials(rng, cfg, GENERIC_T, GENERIC_W, 1.0, z_max=101.0)
    assert flat["eight_T_deg"] > 5 * flat["planar_T_deg"]
    assert flat["deight_w_pct"] > 5 * flat["dplanar_w_pct"]
    # more noise, more error
    quiet = mean_of_trials(rng, cfg, GENERIC_T, GENERIC_W, 0.25)
    loud = mean_of_trials(rng, cfg, GENERIC_T, GENERIC_W, 4.0)
    assert all(loud[k] > quiet[k] for k in METRICS)


def test_tables_and_verdict():
    res = run_bench(SMALL, with_cost=True)
    text = markdown_tables(res)
    assert "| 0.5 | " in text and "| 101 (100.5) |" in text and "| 64 |" in text
    assert len([ln for ln in text.splitlines() if ln.startswith(("| 0.5 | x", "| 2 | z"))]) == 6
    verdict = verdict_text(res)
    for label in ("discrete R", "discrete translation direction", "differential ω",
                  "differential v direction"):
        assert f"{label}: planar better in" in verdict


def _script(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(ROOT / "benchmarks" / "bench_landing_estimators.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)


def test_bench_script_writes_tables_and_rejects_bad_flags(tmp_path):
    bad = _script("--trials", "0")
    assert bad.returncode == 2 and "--trials" in bad.stderr
    ok = _script("--trials", "1", "--no-cost", "--no-plots", "--table", str(tmp_path / "t.md"),
                 "--seed", "3")
    assert ok.returncode == 0, ok.stderr
    assert "machine:" in ok.stdout and "Where the planar algorithm beats" in ok.stdout
    assert "Motion-axis sweep" in (tmp_path / "t.md").read_text(encoding="utf-8")


@pytest.mark.slow
def test_bench_script_writes_the_plots(tmp_path):
    ok = _script("--trials", "1", "--cost-repeats", "3", "--out", str(tmp_path / "fig"))
    assert ok.returncode == 0, ok.stderr
    assert "cost discrete planar:" in ok.stdout
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == ["landing_bench_axes.png", "landing_bench_cost.png",
                    "landing_bench_depth.png", "landing_bench_noise.png"]
    for p in (tmp_path / "fig").glob("*.png"):
        assert p.stat().st_size > 10_000 and p.read_bytes()[:4] == b"\x89PNG"


def test_planar_errors_sit_at_their_cramer_rao_bound():
    """The bound comes from the projection alone (tools/landing_bounds.py), not the estimators:
    the linear planar algorithms should be close to efficient at moderate noise."""
    from tools.landing_bounds import planar_bounds

    cfg = replace(BenchConfig(), trials=30)
    bench = mean_of_trials(np.random.default_rng(8), cfg, GENERIC_T, GENERIC_W, 1.0)
    bound = planar_bounds(cfg, GENERIC_T, GENERIC_W, 1.0, draws=4, seed=8)
    for k in ("planar_R_deg", "planar_T_deg", "dplanar_w_pct", "dplanar_V_deg"):
        assert 0.7 < bench[k] / bound[k] < 1.4, (k, bench[k], bound[k])
