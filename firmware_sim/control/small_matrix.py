"""Small-matrix arithmetic the on-board filters share (both MCUs' Kalman filters)."""

from __future__ import annotations

import numpy as np


def inv3(S: np.ndarray) -> np.ndarray:
    """Inverse of a 3×3 matrix by cofactors (the innovation covariance of a 3-D update).

    Set as a filterpy `KalmanFilter.inv` (its documented hook for the inversion): a third of
    `numpy.linalg.inv`'s cost at this size, equal to it within rounding for a well-conditioned
    S; a singular S raises `numpy.linalg.LinAlgError` as `inv` does.
    """
    (a, b, c), (d, e, f), (g, h, i) = S.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if det == 0.0:
        raise np.linalg.LinAlgError("Singular matrix")
    r = 1.0 / det
    return np.array([[A * r, (c * h - b * i) * r, (b * f - c * e) * r],
                     [B * r, (a * i - c * g) * r, (c * d - a * f) * r],
                     [C * r, (b * g - a * h) * r, (a * e - b * d) * r]])
