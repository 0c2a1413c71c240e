"""Continuous-time delay margins of the paper's loops (docs/margins.md).

Each loop of section VI closes a double integrator through an sPD law: with a pure delay τ in
the loop, L(s) = C(s) e^{−sτ} / s², C(s) = k_d s + k_p (+ k_p/(T_i s) with the trim of the
"airframe" reading). The delay margin is the phase margin over the crossover frequency,
τ_max = PM / ω_c, exact for these loops (|L(jω)| falls monotonically: one crossover).
Optional first-order actuator lag τ_m and a fixed delay already in the loop are folded in,
so the margin left for *extra* delay can be stated stage by stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq


@dataclass(frozen=True)
class LoopMargin:
    """Crossover ω_c (rad/s), phase margin (deg) and delay margin (s) of one loop."""

    crossover_rad_s: float
    phase_margin_deg: float
    delay_margin_s: float


def loop_margin(kd: float, kp: float, integral_time_s: float = 0.0, actuator_lag_s: float = 0.0,
                fixed_delay_s: float = 0.0) -> LoopMargin:
    """Margins of L(s) = (k_d s + k_p + k_p/(T_i s)) / ((τ_m s + 1) s²) · e^{−s τ_0}; the
    delay margin is what delay may be *added* to τ_0 before the loop goes unstable."""
    def gain(w: float) -> float:
        c = complex(kp, kd * w) - (1j * kp / (integral_time_s * w) if integral_time_s else 0)
        return abs(c) / (w * w * abs(complex(1.0, actuator_lag_s * w)))

    wc = brentq(lambda w: gain(w) - 1.0, 1e-3, 1e3)
    c = complex(kp, kd * wc) - (1j * kp / (integral_time_s * wc) if integral_time_s else 0)
    phase = math.atan2(c.imag, c.real) - math.pi - math.atan(actuator_lag_s * wc) \
        - wc * fixed_delay_s
    pm = phase + math.pi
    return LoopMargin(wc, math.degrees(pm), pm / wc if pm > 0 else 0.0)


def closed_form_pd(kd: float, kp: float) -> LoopMargin:
    """The PD loop's margins by hand: ω_c⁴ = k_d² ω_c² + k_p², PM = atan(k_d ω_c / k_p)."""
    wc = math.sqrt((kd * kd + math.sqrt(kd**4 + 4 * kp * kp)) / 2.0)
    pm = math.atan2(kd * wc, kp)
    return LoopMargin(wc, math.degrees(pm), pm / wc)


def table() -> list[tuple[str, LoopMargin]]:
    """The paper's x–y and z loops (Table I), as printed and with the emulator's stages."""
    from firmware_sim.config import ControlGains

    g = ControlGains()
    _, ti = g.integral_times()
    rows = [
        ("x–y (b1, b2), paper's law, no other delay", loop_margin(g.b1, g.b2)),
        ("z (b5, b6), paper's law, no other delay", loop_margin(g.b5, g.b6)),
        ("x–y + trim T_i", loop_margin(g.b1, g.b2, ti)),
        ("z + trim T_i", loop_margin(g.b5, g.b6, ti)),
        ("x–y + trim + lateral rotor lag 40 ms", loop_margin(g.b1, g.b2, ti, 0.040)),
        ("z + trim + main rotor lag 50 ms", loop_margin(g.b5, g.b6, ti, 0.050)),
    ]
    return rows


if __name__ == "__main__":
    for name, m in table():
        print(f"{name:<44} ω_c {m.crossover_rad_s:6.3f} rad/s  PM {m.phase_margin_deg:6.1f}°"
              f"  delay margin {m.delay_margin_s * 1e3:6.0f} ms")
    print(np.round([closed_form_pd(2.3, 1.2).delay_margin_s, closed_form_pd(3.1, 1.8)
                    .delay_margin_s], 4))
