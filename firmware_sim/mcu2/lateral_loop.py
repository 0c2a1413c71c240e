"""The position law of MCU2, eqs. (67)–(68), in the scenario frame.

u_x = −m σ_b(b1 ẋ + b2 (x − x_d)) + k_dx ẋ and u_y likewise with b3, b4 (drag compensated with
+k_d ẋ because the plant's drag is −k_d ẋ); the closed loops are (70)–(71).
"""

from __future__ import annotations

from firmware_sim.control.spd import saturate


def position_spd(pos: tuple[float, float], vel: tuple[float, float],
                 setpoint: tuple[float, float], b: tuple[float, float, float, float],
                 sigma_b: float, trim: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """Wanted horizontal accelerations (ẍ, ẏ) of (70)–(71), m/s²; `trim` (m/s²,
    `control.trim`) is added inside the saturation."""
    b1, b2, b3, b4 = b
    return (-saturate(b1 * vel[0] + b2 * (pos[0] - setpoint[0]) - trim[0], sigma_b),
            -saturate(b3 * vel[1] + b4 * (pos[1] - setpoint[1]) - trim[1], sigma_b))
