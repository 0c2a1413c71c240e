"""Seed 001's seven cases (Table 2) flown on the shared quadrotor plant by tools/ibvs_harness.py:
each case's stated outcome (§6) as a measured property (issue 15's acceptance), and the
evidence behind the default reading (docs/seed001_ibvs.md §7).

The full 30 s flights are `slow` (about 10 s each on an idle core); each has a short version
that runs in the default selection in seconds.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.control.ibvs_controller import IbvsLawOptions
from firmware_sim.ozawa_outcomes import (
    convergence_time,
    feature_error_straightness,
    frame_rows,
    horizontal_settling_time,
    image_point_straightness,
    overshoot_m,
    residual_attitude_rad,
    smoothed,
    straightness,
    vibration_m,
)
from firmware_sim.vehicle.landmarks import PAPER_FOCAL_PX
from protocol.config import ConfigError
from tools.ibvs_harness import Pose, case_from_table, load_case, run_case
from tools.ozawa_noise import feature_noise_m, predicted_vibration_m

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "configs" / "ozawa"

#: Table 2: (initial, final, d1, d2, γ, image period µs, noise px), as printed.
TABLE2 = {1: ("B", "A", 100.0, 0.5, 1.5, 33_000, 0.0), 2: ("B", "A", 10.0, 0.5, 1.5, 33_000, 0.0),
          3: ("B", "A", 100.0, 0.5, 0.0, 33_000, 0.0), 4: ("B", "A", 10.0, 0.5, 0.0, 10_000, 0.0),
          5: ("A", "B", 100.0, 0.5, 1.5, 33_000, 0.0), 6: ("B", "A", 100.0, 0.5, 1.5, 33_000, 2.0),
          7: ("A", "C", 100.0, 0.5, 1.5, 33_000, 2.0)}
#: The points as configured (B at 0.55 m, C at 0.5 m, A's plane: docs/seed001_ibvs.md §7).
POINTS = {"A": ((0.0, 0.0, 0.5), 0.0), "B": ((0.5, 0.5, 0.55), 0.2 * math.pi),
          "C": ((0.0, 0.5, 0.5), 0.0)}
NOISE_AT_A_M = 2.0 * 0.5 / PAPER_FOCAL_PX  # σ_px · Z / f = 7.5 mm at A's 0.5 m


def case(n: int, **overrides):
    return load_case(CASES / f"case{n}.toml", **overrides)


_LOGS: dict[int, object] = {}


def full_run(n: int):
    """The 30 s flight of case n, flown once per session."""
    if n not in _LOGS:
        log = run_case(case(n))
        assert log.outcome == "completed", log.outcome
        _LOGS[n] = log
    return _LOGS[n]


# ---- the configs are Table 2 -------------------------------------------------------------------

@pytest.mark.parametrize("n", sorted(TABLE2))
def test_config_is_table_2(n):
    s, g, d1, d2, gamma, period, noise = TABLE2[n]
    c = case(n)
    assert (c.plant.d1, c.plant.d2, c.gains.gamma) == (d1, d2, gamma)
    assert (c.vision.period_us, c.vision.noise_px) == (period, noise)
    assert c.gains.K_v == (1.0, 1.0) and c.gains.K == (10.0, 10.0, 10.0)  # Table 1
    assert (c.start.position_m, c.start.yaw_rad) == POINTS[s]
    assert (c.goal.position_m, c.goal.yaw_rad) == POINTS[g]
    assert c.control_period_us == 1000 and c.plant.c1 == 4.0
    assert c.law == IbvsLawOptions()  # the printed law (56)


def test_bad_keys_are_named():
    with pytest.raises(ConfigError, match="plant.d3"):
        case_from_table({"plant": {"d3": 1.0}})
    with pytest.raises(ConfigError, match="vision.period_us"):
        case_from_table({"vision": {"period_us": -1}})
    with pytest.raises(ConfigError, match="start.position_m"):
        case_from_table({"start": {"position_m": [0.0, 0.0, -1.0]}})
    with pytest.raises(ConfigError, match="vision.period_us"):
        case_from_table({"vision": {"period_us": 1500}})  # not a multiple of 1 ms
    with pytest.raises(ConfigError, match="imu.model"):
        case_from_table({"imu": {"model": "perfect"}})


# ---- short versions (default selection) -------------------------------------------------------

def test_short_case1_heads_for_the_goal_and_repeats_bit_for_bit():
    """3 s of case 1: the horizontal error shrinks, the yaw error shrinks; a second run with the
    same seed is identical (and with noise, case 6, too)."""
    log = run_case(case(1, duration_s=3.0))
    assert log.outcome == "completed"
    e = np.linalg.norm(log.position_error_m[:, :2], axis=1)
    assert e[-1] < 0.6 * e[0]
    yaw = np.abs(log.orientation_error_rad[:, 2])
    assert yaw[-1] < 0.8 * yaw[0]
    assert len(log.frame_t_s) == 91  # a frame every 33 ms, t = 0 … 2.97 s
    again = run_case(case(1, duration_s=3.0))
    np.testing.assert_array_equal(log.position_m, again.position_m)
    a, b = run_case(case(6, duration_s=1.0)), run_case(case(6, duration_s=1.0))
    np.testing.assert_array_equal(a.frame_uv, b.frame_uv)
    assert not np.array_equal(a.frame_uv, run_case(case(6, duration_s=1.0, seed=99)).frame_uv)


@pytest.mark.parametrize("n", sorted(TABLE2))
def test_short_every_case_heads_for_its_goal(n):
    """The first 3 s of each case: the flight stays in the law's domain, the position error
    falls below 60 % of its start and the image-feature error |Δs| below 50 %, and the tilt
    stays under 45° (measured: 52 % and 44 % at worst, case 5 / case 1; tilt 40° in case 5)."""
    log = run_case(case(n, duration_s=3.0))
    assert log.outcome == "completed"
    e = np.linalg.norm(log.position_error_m, axis=1)
    ds = np.linalg.norm(log.ds, axis=1)
    assert e[-1] < 0.6 * e[0]
    assert ds[-1] < 0.5 * ds[0]
    assert math.degrees(float(np.max(log.tilt_rad))) < 45.0


def test_short_hover_at_A_holds_with_the_linear_friction_and_cycles_without():
    """The linearisation of §4: with quadratic friction only, (56) has an unstable pair at A;
    c1 = 4 N·s/m (above the 3.2 N·s/m threshold) makes it converge. 4 s from 2 cm off A."""
    start = Pose((0.02, 0.0, 0.5), 0.0)
    with_c1 = run_case(case(1, start=start, duration_s=4.0))
    e = np.abs(with_c1.position_error_m[:, 0])
    assert e[-1] < 0.5 * 0.02 and with_c1.outcome == "completed"
    without = run_case(case(1, start=start, duration_s=4.0,
                            plant=replace(case(1).plant, c1=0.0)))
    late = without.t_s > 2.0
    assert np.max(np.abs(without.position_error_m[late, 0])) > 0.01  # grows into the cycle


def test_short_printed_heights_tip_the_vehicle_over():
    """At the printed 5.5 m of point B, K = 10 I3 cannot hold the tilt (k < m g Z(1 + n)):
    within 3 s of case 1 the tilt passes 60° — with or without the linear friction."""
    B55 = Pose((0.5, 0.5, 5.5), 0.2 * math.pi)
    for c1 in (0.0, 4.0):
        c = case(1, start=B55, duration_s=3.0, plant=replace(case(1).plant, c1=c1))
        log = run_case(c)
        assert math.degrees(float(np.max(log.tilt_rad))) > 60


def test_short_noisy_imu_flies_like_the_true_one():
    """The IMU option: imu.py's MEMS model at 1 kHz and the complementary filter for ʳy; over
    2 s of case 1 the trajectory stays within a few mm of the true-IMU one."""
    c = case(1, duration_s=2.0)
    true = run_case(c)
    noisy = run_case(replace(c, imu=replace(c.imu, model="noisy")))
    assert noisy.outcome == "completed"
    assert np.max(np.abs(noisy.position_m - true.position_m)) < 0.01


def test_straightness_measure():
    t = np.linspace(0, 1, 50)[:, None]
    assert straightness(np.hstack([t, 2 * t])) == pytest.approx(0.0, abs=1e-12)
    arc = np.hstack([np.cos(np.pi * t / 2), np.sin(np.pi * t / 2)])  # quarter circle
    assert straightness(arc) == pytest.approx((1 - math.cos(math.pi / 4)) / math.sqrt(2),
                                              rel=1e-3)


# ---- the stated outcomes, full flights ---------------------------------------------------------

@pytest.mark.slow
def test_case1_converges_by_20_s():
    """Case 1: "the errors converge to zero around 15 s" — < 1 cm and < 0.5° of yaw by 20 s."""
    t = convergence_time(full_run(1))
    assert t is not None and t < 20.0


@pytest.mark.slow
def test_case2_overshoots_more_and_settles_later_horizontally():
    """Case 2 (d1 = 10): "under-damped and the convergence is retarded compared to Case 1" —
    more than twice case 1's overshoot, and the horizontal error settles (1 cm) later."""
    one, two = full_run(1), full_run(2)
    assert overshoot_m(two) > 2 * overshoot_m(one)
    assert horizontal_settling_time(two) > horizontal_settling_time(one) + 2.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="not reproduced: case 1's 3-D convergence is set by its "
                   "slow vertical mode (−k_v1/c1 ≈ −0.27/s after the tilt biases a_n), which "
                   "case 2 does not excite as much (docs/seed001_ibvs.md §7)")
def test_case2_converges_later_than_case1_in_the_full_criterion():
    assert convergence_time(full_run(2)) > convergence_time(full_run(1))


@pytest.mark.slow
def test_case3_keeps_a_limit_cycle_that_case4_reduces():
    """Case 3 (γ = 0): "residual errors remain … as in a limit cycle … due to the sampling
    time of the visual data"; case 4 (10 ms images) improves it. Measured: the attitude
    oscillation after 20 s (the yaw loop Î_z s² + k_v2 fed by 33 ms-held images) stays above
    0.05° in case 3 and does not decay (its last 5 s within 20 % of the 5 s before); case 4's
    is below half of it."""
    three, four = full_run(3), full_run(4)
    a3 = residual_attitude_rad(three, 20.0)
    assert math.degrees(a3) > 0.05
    early, late = residual_attitude_rad(three, 20.0, 25.0), residual_attitude_rad(three, 25.0)
    assert late > 0.8 * early
    assert residual_attitude_rad(four, 20.0) < 0.5 * a3


@pytest.mark.slow
def test_case5_settles_later_horizontally_than_case1():
    """Case 5 (A → B, the landmarks not below the goal): "a little bit slower than in Case 1" —
    its horizontal error settles later, within 10 s of case 1's."""
    one, five = horizontal_settling_time(full_run(1)), horizontal_settling_time(full_run(5))
    assert one < five < one + 10.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="not reproduced: the full criterion is set by case 1's "
                   "slow vertical mode (docs/seed001_ibvs.md §7)")
def test_case5_converges_later_than_case1_in_the_full_criterion():
    assert convergence_time(full_run(5)) > convergence_time(full_run(1))


@pytest.mark.slow
def test_case6_vibration_is_below_the_image_noise():
    """Case 6 (2 px noise): "the magnitudes are smaller than those in the image" — the position
    error's standard deviation after 20 s, every axis, is below the 2 px noise projected at
    A's height, σ·Z/f = 7.5 mm; and the run still converges to within 1 cm."""
    six = full_run(6)
    assert NOISE_AT_A_M == pytest.approx(7.5e-3)
    assert vibration_m(six, 20.0) < NOISE_AT_A_M
    assert np.max(np.linalg.norm(six.position_error_m[six.t_s > 20.0], axis=1)) < 0.01


@pytest.mark.slow
def test_case6_vibration_matches_the_linear_noise_prediction():
    """The first-principles check of docs/seed001_ibvs.md §7: the noise's share of case 6's
    pose (case 6 minus case 1, the same flight without noise) after 20 s has, per horizontal
    axis, the σ that the linearised loop predicts from 2 px at the goal (tools/ozawa_noise:
    1.90 mm in x, 1.39 mm in y), within −30 %/+20 % (measured 0.88×, 0.89×)."""
    six, one = full_run(6), full_run(1)
    late = six.t_s >= 20.0
    measured = np.std((six.position_error_m - one.position_error_m)[late], axis=0)
    predicted = predicted_vibration_m(case(6))
    assert feature_noise_m(case(6)) == pytest.approx(3.75e-3)
    for axis in (0, 1):
        assert 0.7 < measured[axis] / predicted[axis] < 1.2, (axis, measured, predicted)


@pytest.mark.slow
def test_case7_horizontal_feature_errors_are_near_straight():
    """Case 7 (A → C in A's horizontal plane, 2 px noise): "the image errors are almost
    straight lines". Measured: the path of the horizontal feature errors (Δx_n, Δy_n) at the
    frames, averaged over 9 frames (0.3 s) against the noise, strays from its chord by less
    than 5 % of the chord's length (measured 2.4 %); and the run converges by 20 s."""
    seven = full_run(7)
    path = smoothed(seven.ds[frame_rows(seven)][:, :2], 9)
    assert straightness(path) < 0.05
    t = convergence_time(seven)
    assert t is not None and t < 20.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="not reproduced: the ≈ 30° roll the transient needs "
                   "against d1 = 100 kg/m (and that Table 1's K = 10 I3 allows) moves a_n and "
                   "every image point; measured 0.20 (features) and 0.33 (points) "
                   "(docs/seed001_ibvs.md §7)")
def test_case7_all_feature_errors_and_image_points_are_near_straight():
    seven = full_run(7)
    assert feature_error_straightness(seven, smooth_frames=9) < 0.10
    assert image_point_straightness(seven) < 0.10
