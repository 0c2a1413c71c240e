"""Seed 003's closed-loop landing (issue 16 item 5): the harness end to end, its config file.

The full landing from the seed's start (2, 1, 5) m takes ~20 s of CPU (rendering and corner
detection at 30 Hz for 18 s of flight): those runs are `slow`. The suite keeps a short landing
— 2 m above the hover point, 1.2 m aside, the camera at 15 Hz — through the same parts.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.landing_config import (
    LandingConfig,
    LandingConfigError,
    landing_config_from_dict,
    load_landing_config,
)
from tools.landing_harness import main, run_landing

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "landing.toml"


def _short(px: float, seed: int = 1) -> LandingConfig:
    cfg = load_landing_config(CONFIG).with_noise(px, seed)
    return replace(cfg,
                   landing=replace(cfg.landing, start_offset_m=(1.0, 0.6, -2.0),
                                   start_euler_rad=(0.0, 0.0, 0.3)),
                   pad_camera=replace(cfg.pad_camera, rate_hz=15.0),
                   descent=replace(cfg.descent, t_approach_s=4.0, t_hold_s=1.0,
                                   t_descent_s=4.0),
                   session=replace(cfg.session, duration_s=14.0))


def _check_landed(res, max_error_m: float, max_speed: float) -> None:
    assert res.touchdown is not None and not res.diverged, res.summary()
    assert res.touchdown_error_m < max_error_m
    assert 0.05 < res.touchdown_speed_m_s < max_speed
    # the estimate travelled: fixes were sent, arrived, and were used by the filter
    assert res.stats["fixes"] > 20 and res.stats["filter_fixes"] > 0.9 * res.stats["fixes"]
    assert res.stats["bad_messages"] == 0


def test_config_file_is_the_seed_setting():
    cfg = load_landing_config(CONFIG)
    assert cfg.landing.start_offset_m == (2.0, 1.0, -5.0)
    assert cfg.landing.start_euler_rad == (0.0, 0.0, 0.4)
    assert cfg.controller.outer_poles == (-2.0, -0.45)
    assert cfg.controller.thrust_pole == -5.0
    assert cfg == landing_config_from_dict({})  # the file states the defaults


def test_short_landing_without_noise():
    res = run_landing(_short(0.0))
    _check_landed(res, 0.05, 0.5)
    # the fixes against the truth at their exposures: noise-free vision is good to cm
    err = np.linalg.norm(res.fixes[:, 2:5] - res.fix_truth, axis=1)
    assert np.median(err) < 0.02
    # the latency the vehicle saw: the frame on USB, 20 ms of vision, the modem
    lat = res.fixes[:, 1] - res.fixes[:, 0]
    assert np.all(lat >= 0.020)


def test_short_landing_at_2px():
    res = run_landing(_short(2.0))
    _check_landed(res, 0.15, 0.5)


def test_same_seed_same_flight():
    a = run_landing(replace(_short(2.0), session=replace(_short(2.0).session, duration_s=2.0)))
    b = run_landing(replace(_short(2.0), session=replace(_short(2.0).session, duration_s=2.0)))
    assert np.array_equal(a.position, b.position) and np.array_equal(a.fixes, b.fixes)


@pytest.mark.slow
@pytest.mark.parametrize("px", [0.0, 2.0])
def test_full_landing_from_the_seed_start(px):
    res = run_landing(load_landing_config(CONFIG).with_noise(px, 1))
    _check_landed(res, 0.1 if px == 0 else 0.2, 0.5)


@pytest.mark.parametrize("table, match", [
    ({"landing": {"start_offset": [1, 2, 3]}}, r"\[landing\] start_offset: unknown key"),
    ({"nosuch": {}}, r"\[nosuch\]: unknown section"),
    ({"noise": {"correspondence_px": -1.0}}, r"\[noise\] correspondence_px must be ≥ 0"),
    ({"noise": {"correspondence_px": "1"}}, r"\[noise\] correspondence_px must be a finite"),
    ({"pad_camera": {"mount": "up"}}, r"\[pad_camera\] mount"),
    ({"landing": {"start_offset_m": [0, 0, 2.0]}}, r"below the ground"),
    ({"controller": {"outer_poles": [-2.0]}}, r"\[controller\] outer_poles must be a list of 2"),
])
def test_bad_config_names_the_key(table, match):
    with pytest.raises(LandingConfigError, match=match):
        landing_config_from_dict(table)


def test_cli_bad_input_exits_2_and_starts_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[noise]\ncorrespondence_px = -2.0\n")
    assert main(["--config", str(bad)]) == 2
    assert "[noise] correspondence_px" in capsys.readouterr().err
    assert main(["--config", str(tmp_path / "none.toml")]) == 2
    r = subprocess.run([sys.executable, "-m", "tools.landing_harness", "--config", str(CONFIG),
                        "--noise-px", "-1"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "--noise-px" in r.stderr
