"""The altitude law of MCU1, eq. (69): u = −m σ_b(b5 ż + b6 (z − z_d)) + m g − b ū + k_dz ż.

The −b ū (extra lift of the lateral rotors) is removed by the mixer with the rest of the
lateral wrench; drag is compensated with +k_dz ż because the plant's drag is −k_dz ż. The
closed loop is (72): z̈ = −σ_b(b5 ż + b6 (z − z_d)).
"""

from __future__ import annotations

from firmware_sim.control.spd import saturate


def altitude_thrust(z: float, vz: float, z_d: float, b5: float, b6: float, sigma_b: float,
                    mass: float, gravity: float, drag_z: float, trim: float = 0.0) -> float:
    """Vertical thrust u (N) of (69), before the lateral extra lift is taken off; `trim`
    (m/s², `control.trim`) is added inside the saturation."""
    return (-mass * saturate(b5 * vz + b6 * (z - z_d) - trim, sigma_b) + mass * gravity
            + drag_z * vz)
