"""Saturated proportional–derivative control, the paper's sPD (eqs. 57–60, 67–69, 74).

σ_p(s) = clamp(s, −p, p) (60). Every law of the paper has the shape
u = σ_p(−k_d·ẋ − k_p·(x − x_d)), which makes the closed loop the saturated double integrator
(73)–(74) whose Lyapunov function (75) proves it stable for any k_p, k_d > 0.
"""

from __future__ import annotations


def saturate(s: float, p: float) -> float:
    """σ_p(s), eq. (60)."""
    return p if s > p else -p if s < -p else s


def spd(error: float, rate: float, kp: float, kd: float, limit: float) -> float:
    """σ_limit(−kd·rate − kp·error): the sPD law of eqs. (57)–(59), (70)–(72)."""
    return saturate(-kd * rate - kp * error, limit)
