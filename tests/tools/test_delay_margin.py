"""The continuous-time delay margins of docs/margins.md: the numeric loop analysis against the
hand-derived closed form, and against a time-domain simulation of the delayed loop."""

from __future__ import annotations

import numpy as np
import pytest

from tools.delay_margin import closed_form_pd, loop_margin


@pytest.mark.parametrize("kd, kp", [(2.3, 1.2), (3.1, 1.8)])
def test_numeric_margin_is_the_closed_form(kd, kp):
    a, b = loop_margin(kd, kp), closed_form_pd(kd, kp)
    assert a.crossover_rad_s == pytest.approx(b.crossover_rad_s, rel=1e-9)
    assert a.delay_margin_s == pytest.approx(b.delay_margin_s, rel=1e-9)


def test_table_one_xy_loop_margin_is_574_ms():
    m = closed_form_pd(2.3, 1.2)
    assert m.crossover_rad_s == pytest.approx(2.3557, abs=1e-4)
    assert m.phase_margin_deg == pytest.approx(77.51, abs=0.01)
    assert m.delay_margin_s == pytest.approx(0.5743, abs=1e-4)


def _delayed_loop_grows(kd: float, kp: float, tau: float, t_end: float = 60.0) -> bool:
    """ẍ(t) = −k_d ẋ(t − τ) − k_p x(t − τ) by Euler at 1 ms: does the oscillation grow?"""
    h = 1e-3
    n, lag = int(t_end / h), int(round(tau / h))
    x, v = np.zeros(n), np.zeros(n)
    x[: lag + 1] = 0.01
    for k in range(lag, n - 1):
        a = -kd * v[k - lag] - kp * x[k - lag]
        v[k + 1] = v[k] + a * h
        x[k + 1] = x[k] + v[k + 1] * h
    half = n // 2
    return np.abs(x[half:]).max() > np.abs(x[:half]).max()


def test_the_delayed_loop_goes_unstable_at_the_margin():
    m = closed_form_pd(2.3, 1.2)
    assert not _delayed_loop_grows(2.3, 1.2, 0.9 * m.delay_margin_s)
    assert _delayed_loop_grows(2.3, 1.2, 1.1 * m.delay_margin_s)


def test_actuator_lag_and_fixed_delay_eat_into_the_margin():
    base = loop_margin(2.3, 1.2)
    lagged = loop_margin(2.3, 1.2, actuator_lag_s=0.04)
    assert lagged.delay_margin_s < base.delay_margin_s
    fixed = loop_margin(2.3, 1.2, fixed_delay_s=0.1)
    assert fixed.delay_margin_s == pytest.approx(base.delay_margin_s - 0.1, abs=1e-9)
