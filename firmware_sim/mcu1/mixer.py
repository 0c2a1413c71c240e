"""MCU1's mixer: body thrust and torques → the four main-rotor thrusts → PWM M1..M4.

The main rotors produce F_z and (τ_x, τ_y, τ_z) through four columns of the wrench matrix W
(`vehicle.rotors`). The lateral rotors' part of the wrench — their moments Δτ_{x,y}, reaction
torques and the extra lift b·ū with its moment (eq. 36) — is known from u_x, u_y (received
from MCU2 over CAN) and is subtracted first: this is the −Δτ of the linearising law (48) and
the −b·ū of (69) (the split into f5..f8: `firmware_sim.control.lateral_thrust`). The 4×4
main block is inverted once.
"""

from __future__ import annotations

import numpy as np

from firmware_sim.vehicle.rotors import LATERAL, MAIN, MotorMap


class MainRotorMixer:
    """Solves W_main f = wrench − W_lat f_lat for the main thrusts, saturated per motor.

    The 4×4 products are written out in scalar Python (a numpy call per 4-vector costs more
    than the arithmetic); the matrices are the same, so the thrusts agree with the numpy
    products to the last bit or two of rounding.
    """

    def __init__(self, W: np.ndarray, maps: list[MotorMap]) -> None:
        rows = [2, 3, 4, 5]  # F_z, τ_x, τ_y, τ_z
        self.W_main_inv = np.linalg.inv(W[np.ix_(rows, list(MAIN))])
        self.W_lat = W[np.ix_(rows, list(LATERAL))]
        self.maps = [maps[i] for i in MAIN]
        self._inv = tuple(tuple(r) for r in self.W_main_inv.tolist())
        self._lat = tuple(tuple(r) for r in self.W_lat.tolist())
        self._max = tuple(float(m.max_thrust_n) for m in self.maps)

    def thrusts(self, fz: float, tau: tuple[float, float, float],
                lateral: tuple[float, float, float, float]) -> np.ndarray:
        """Main-rotor thrusts (N, clipped to 0..max) for the wanted body F_z and torques."""
        l5, l6, l7, l8 = lateral
        (a0, b0, c0, d0), (a1, b1, c1, d1), (a2, b2, c2, d2), (a3, b3, c3, d3) = self._lat
        # want = (F_z, τ) − W_lat f_lat
        w0 = fz - (a0 * l5 + b0 * l6 + c0 * l7 + d0 * l8)
        w1 = tau[0] - (a1 * l5 + b1 * l6 + c1 * l7 + d1 * l8)
        w2 = tau[1] - (a2 * l5 + b2 * l6 + c2 * l7 + d2 * l8)
        w3 = tau[2] - (a3 * l5 + b3 * l6 + c3 * l7 + d3 * l8)
        f = []
        for (a, b, c, d), hi in zip(self._inv, self._max, strict=True):
            v = a * w0 + b * w1 + c * w2 + d * w3  # f = W_main⁻¹ want
            f.append(0.0 if v < 0.0 else hi if v > hi else v)
        return np.array(f)

    def pwm(self, thrusts: np.ndarray) -> list[int]:
        """PWM pulse per main motor for the given thrusts."""
        values = thrusts.tolist() if isinstance(thrusts, np.ndarray) else thrusts
        return [m.pwm_for_thrust(float(f)) for m, f in zip(self.maps, values, strict=True)]
