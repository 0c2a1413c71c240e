"""MCU1's mixer: body thrust and torques → the four main-rotor thrusts → PWM M1..M4.

The main rotors produce F_z and (τ_x, τ_y, τ_z) through four columns of the wrench matrix W
(`vehicle.rotors`). The lateral rotors' part of the wrench — their moments Δτ_{x,y}, reaction
torques and the extra lift b·ū with its moment (eq. 36) — is known from u_x, u_y (received
from MCU2 over CAN) and is subtracted first: this is the −Δτ of the linearising law (48) and
the −b·ū of (69). The 4×4 main block is inverted once.
"""

from __future__ import annotations

import numpy as np

from firmware_sim.vehicle.rotors import LATERAL, MAIN, MotorMap


def lateral_thrusts(u_x: float, u_y: float) -> tuple[float, float, float, float]:
    """(f5, f6, f7, f8) ≥ 0 realising u_x = f5 − f7 (27) and u_y = f8 − f6 (28)."""
    return (u_x if u_x > 0 else 0.0, -u_y if u_y < 0 else 0.0,
            -u_x if u_x < 0 else 0.0, u_y if u_y > 0 else 0.0)


class MainRotorMixer:
    """Solves W_main f = wrench − W_lat f_lat for the main thrusts, saturated per motor."""

    def __init__(self, W: np.ndarray, maps: list[MotorMap]) -> None:
        rows = [2, 3, 4, 5]  # F_z, τ_x, τ_y, τ_z
        self.W_main_inv = np.linalg.inv(W[np.ix_(rows, list(MAIN))])
        self.W_lat = W[np.ix_(rows, list(LATERAL))]
        self.maps = [maps[i] for i in MAIN]

    def thrusts(self, fz: float, tau: tuple[float, float, float],
                lateral: tuple[float, float, float, float]) -> np.ndarray:
        """Main-rotor thrusts (N, clipped to 0..max) for the wanted body F_z and torques."""
        want = np.array([fz, tau[0], tau[1], tau[2]]) - self.W_lat @ np.asarray(lateral)
        f = self.W_main_inv @ want
        return np.clip(f, 0.0, [m.max_thrust_n for m in self.maps])

    def pwm(self, thrusts: np.ndarray) -> list[int]:
        """PWM pulse per main motor for the given thrusts."""
        return [m.pwm_for_thrust(float(f)) for m, f in zip(self.maps, thrusts, strict=True)]
