"""Issue 11's acceptance on the default stereo path: the paper's measurement (target centre,
body frame) with MCU1's attitude at the exposure, an attitude estimate that survives the
lateral manoeuvres, and a plant that is not the model (default [plant] tolerances).

Four 30 s in-process hovers (seeds 7 and 8, vertex noise σ = 0 and 0.5 px through
`camera.pixel_noise_px`, default image noise); the full table (also 0.25 and 1 px) is
`benchmarks/bench_hover_noise.py`.
"""

from __future__ import annotations

import numpy as np
import pytest

from tools.config import load_config
from tools.session import InProcessSession

CASES = [(7, 0.0), (8, 0.0), (7, 0.5), (8, 0.5)]


@pytest.fixture(scope="module", params=CASES, ids=[f"seed{s}-{p}px" for s, p in CASES])
def hover(request, tmp_path_factory):
    seed, sigma = request.param
    out = tmp_path_factory.mktemp(f"hover{seed}")
    cfg = load_config(overrides=["session.duration_s=30", f"session.seed={seed}",
                                 f"camera.pixel_noise_px={sigma}"])
    summary = InProcessSession(cfg, out).run()
    truth = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    return cfg, summary, truth


def test_hover_bounds_with_every_frame_located(hover):
    cfg, s, _ = hover
    h, v = s["hover"], s["vision"]
    print(f"rms_xy {h['rms_xy_m'] * 1e3:.1f} mm, rms_z {h['rms_z_m'] * 1e3:.1f} mm, "
          f"tilt {h['max_tilt_deg']:.2f} deg, fix error {v['rms_error_m'] * 1e3:.1f} mm")
    assert h["rms_xy_m"] <= 0.03 and h["rms_z_m"] <= 0.03 and h["max_tilt_deg"] <= 5.0
    assert v["located"] == v["frames"] >= 545
    assert s["events"] == []
    assert max(abs(x) for x in s["plant"]["thrust_rel"]) > 0  # the plant is not the model


def test_attitude_estimate_within_half_a_degree(hover):
    _, s, _ = hover
    err = s["attitude_error_deg"]
    for axis in ("psi", "theta", "phi"):
        assert err[axis]["max"] <= 0.5 and err[axis]["rms"] <= 0.2, (axis, err[axis])


def test_the_overdamped_transient_overshoots_by_at_most_30_mm(hover):
    """The transient from the default start (the 10 s settle window), on the default hover's
    vertex noise (0 px); with 0.5 px the fixes' noise, not the transient, sets the excursions
    (12 mm rms in depth) and the hover bounds above are what holds."""
    cfg, _, d = hover
    if cfg.camera.pixel_noise_px > 0:
        pytest.skip("overshoot is a property of the default (0 px) transient")
    sp = cfg.scenario.setpoint_m
    transient = d["t_s"] < cfg.session.settle_window_s
    for k, name in ((0, "x_m"), (1, "y_m")):
        start = cfg.scenario.initial_offset_m[k]
        e = d[name][transient] - sp[k]
        overshoot = max(0.0, float(np.max(-np.sign(start) * e)))
        print(f"{name} overshoot {overshoot * 1e3:.1f} mm")
        assert overshoot <= 0.030, (name, overshoot)
