"""The paper hover through the real vision path (the default position source)."""

from __future__ import annotations

import json

import pytest

from tools.config import load_config
from tools.session import InProcessSession


@pytest.fixture(scope="module")
def stereo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stereo")
    cfg = load_config(overrides=["session.duration_s=30", "session.seed=7"])
    assert cfg.session.position_source == "stereo"  # vision is the default
    summary = InProcessSession(cfg, out).run()
    return summary, out


def test_paper_hover_through_vision_meets_the_bounds(stereo_run):
    s, _ = stereo_run
    h = s["hover"]
    assert s["position_source"] == "stereo"
    assert h["rms_xy_m"] <= 0.03
    assert h["rms_z_m"] <= 0.03
    assert h["max_tilt_deg"] <= 5.0


def test_vision_locates_almost_every_frame_and_reports_its_error(stereo_run):
    s, out = stereo_run
    v = s["vision"]
    assert v["frames"] >= int(30 / 0.055) - 1
    assert v["located"] >= 0.99 * v["frames"]
    # Errors are measured against truth at exposure; a few mm at 2 grey levels of noise.
    assert 0 < v["rms_error_m"] < 0.02
    assert v["p99_error_m"] >= v["rms_error_m"] * 0.5
    assert v["processing_ms"]["median"] > 0
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["vision"]["frames"] == v["frames"]


def test_camera_and_vision_rates_are_the_papers_18_fps(stereo_run):
    s, _ = stereo_run
    r = s["rates_hz"]
    nominal = 1e6 / 55_000
    assert r["camera"] == pytest.approx(nominal, rel=1e-3)
    assert r["vision"] == pytest.approx(nominal, rel=1e-3)
    assert r["lateral_loop"] == pytest.approx(nominal, rel=1e-3)


def test_attitude_prior_session_keeps_the_target_in_view():
    """With `vision.use_attitude_prior` the pose fit leans on MCU1's attitude, which is off by
    1–2° (tilt) and more (yaw, through the magnetometer's tilt compensation) while the aircraft
    accelerates. Taken as exact it put the fixes 3–8 cm off, the aircraft flew the target out
    of view and `vision_stale` fired at 3.7 s; weighed as a prior of σ = 2° it flies."""
    cfg = load_config(overrides=["session.duration_s=6", "session.seed=7",
                                 "camera.pixel_noise_px=0.0", "vision.use_attitude_prior=true"])
    s = InProcessSession(cfg, None).run()
    v = s["vision"]
    assert [e["cause"] for e in s["events"]] == []
    assert v["located"] == v["frames"]
    assert v["rms_error_m"] < 0.03  # 0.054 m (over 30 s) with the exact prior
