"""The lateral rotors' split of a body force: shared by both MCUs.

MCU2 realises (u_x, u_y) with M5..M8, each rotor pushing one way; MCU1 needs the same split to
subtract the lateral rotors' moments and extra lift from its wrench (the −Δτ of (48), the −b·ū
of (69)). One function, so the two computers can never disagree on it.
"""

from __future__ import annotations


def lateral_thrusts(u_x: float, u_y: float) -> tuple[float, float, float, float]:
    """(f5, f6, f7, f8) ≥ 0 realising u_x = f5 − f7 (27) and u_y = f8 − f6 (28)."""
    return (u_x if u_x > 0 else 0.0, -u_y if u_y < 0 else 0.0,
            -u_x if u_x < 0 else 0.0, u_y if u_y > 0 else 0.0)
