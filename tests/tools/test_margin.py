"""`sitl margin`: bisection against known thresholds, the pass/fail rule, one real short run."""

from __future__ import annotations

import json

import pytest

from protocol.config import ConfigError
from tools.margin import DEFAULT_BOUNDS, Evaluation, bisect_margin, check, parse_bounds
from tools.sitl_cli import main


def threshold(t: float, calls: list[float] | None = None):
    """A synthetic criterion: values ≤ t pass."""
    def evaluate(v: float) -> Evaluation:
        if calls is not None:
            calls.append(v)
        return Evaluation(v, v <= t, "ok" if v <= t else "too big")
    return evaluate


def test_bisection_finds_a_known_threshold() -> None:
    calls: list[float] = []
    res = bisect_margin(threshold(0.37, calls), 0.0, 1.0, 0.01)
    assert res.passed is not None and res.failed is not None
    assert res.margin == res.passed.value and res.margin <= 0.37 < res.failed.value
    assert res.failed.value - res.margin <= 0.01 and 0.37 - res.margin <= 0.01
    assert calls[:2] == [0.0, 1.0] and len(calls) == 2 + 7  # ceil(log2(100)) halvings


def test_bisection_on_an_integer_key_is_exact() -> None:
    res = bisect_margin(threshold(137), 0, 1000, 1, integer=True)
    assert res.margin == 137 and res.failed is not None and res.failed.value == 138


def test_bisection_edges() -> None:
    low_fails = bisect_margin(threshold(-1), 0, 10, 1)
    assert low_fails.margin is None and low_fails.failed.value == 0
    high_passes = bisect_margin(threshold(99), 0, 10, 1)
    assert high_passes.margin == 10 and high_passes.failed is None
    with pytest.raises(ConfigError):
        bisect_margin(threshold(1), 5, 5, 1)


def test_check_and_bounds() -> None:
    ok = {"seed": 7, "crashed": False, "rms_xy_m": 0.02, "rms_z_m": 0.01, "max_tilt_deg": 2.0}
    assert check([ok], DEFAULT_BOUNDS) == (True, "within bounds")
    passed, why = check([ok, {**ok, "seed": 8, "rms_xy_m": 0.05}], DEFAULT_BOUNDS)
    assert not passed and "seed 8" in why and "rms_xy_m" in why
    passed, why = check([{**ok, "crashed": True, "error": "boom"}], DEFAULT_BOUNDS)
    assert not passed and "boom" in why
    assert parse_bounds(["rms_xy_m=0.05,max_tilt_deg=10"]) == {"rms_xy_m": 0.05,
                                                               "max_tilt_deg": 10.0}
    assert parse_bounds([]) == DEFAULT_BOUNDS
    with pytest.raises(ConfigError, match="rms_foo"):
        parse_bounds(["rms_foo=1"])


def test_real_margin_of_the_fix_latency(tmp_path, capsys) -> None:
    """A short real bisection on an integer key (ideal sensor's latency, 3 s flights)."""
    rc = main(["margin", "--param", "ideal_sensor.latency_us", "--range", "0,2000000",
               "--tol", "300000", "--duration", "3", "--set", "session.position_source=ideal",
               "--set", "session.settle_window_s=1", "--bounds", "rms_xy_m=0.1",
               "--out", str(tmp_path)])
    assert rc == 0
    rec = json.loads((tmp_path / "margin.json").read_text())
    evals = rec["evaluations"]
    assert evals[0]["value"] == 0 and evals[0]["passed"]
    assert rec["margin"] is not None and rec["margin"] == rec["passed"]
    if rec["failed"] is not None:
        assert rec["failed"] - rec["margin"] <= 300000
        assert all(e["passed"] == (e["value"] <= rec["margin"]) for e in evals)
    out = capsys.readouterr().out
    assert "margin: ideal_sensor.latency_us" in out and "rerun: sitl run" in out
    assert all(float(e["value"]).is_integer() for e in evals)  # an integer key stays whole


def test_bad_param_exits_2(capsys) -> None:
    assert main(["margin", "--param", "modem.nope", "--range", "0,1"]) == 2
    assert "modem.nope" in capsys.readouterr().err


def test_the_failing_seed_is_the_one_shown() -> None:
    import argparse

    from tools.margin import _spec_of

    ok = {"run_id": "m01-s7", "seed": 7, "duration_s": 3.0, "crashed": False, "rms_xy_m": 0.01,
          "rms_z_m": 0.01, "max_tilt_deg": 1.0}
    bad = {**ok, "run_id": "m01-s8", "seed": 8, "rms_z_m": 0.05}
    args = argparse.Namespace(param="modem.latency_ms", overrides=[], config=None)
    spec = _spec_of(Evaluation(140.0, False, "seed 8", [ok, bad]), args, False, DEFAULT_BOUNDS)
    assert spec.seed == 8 and "--seed 8" in spec.command()
    assert "modem.latency_ms=140.0" in spec.command()
