"""The continuous–discrete extended Kalman filter of seed 002 (Algorithm 2, Table 4).

Prediction (lines 4–8): N Euler sub-steps of length T_out/N per output period,
x̂ ← x̂ + (T_out/N) f(x̂, u); A = ∂f/∂x at the new x̂; P ← P + (T_out/N)(AP + PAᵀ + GQGᵀ).
Correction (lines 9–13), whenever a sensor reports: L = PCᵀ(R + CPCᵀ)⁻¹, x̂ ← x̂ + L(y − c(x̂)),
P ← (I − LC)P.

The correction is filterpy's `ExtendedKalmanFilter.update` (it keeps the innovation y and its
covariance S, from which the NIS comes, and updates P in Joseph form,
(I − LC)P(I − LC)ᵀ + LRLᵀ: the seed's (I − LC)P in exact arithmetic, but it stays symmetric and
positive definite in floating point). The prediction is this module's own code: filterpy's
`predict` is the discrete x ← Fx + Bu, P ← FPFᵀ + Q of a fixed-step model, whereas Algorithm 2
integrates the nonlinear f and the Riccati equation Ṗ = AP + PAᵀ + GQGᵀ over an output period
of any length with its own sub-steps.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# model(x) → (f(x), A(x), G Q Gᵀ (x)) for the inputs of the current period.
Model = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
Residual = Callable[[np.ndarray, np.ndarray], np.ndarray]


class ContinuousDiscreteEKF:
    """State x̂, covariance P; `propagate` over T_out, `update` on a measurement."""

    def __init__(self, x0: np.ndarray, P0: np.ndarray, n_substeps: int) -> None:
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        n = x0.size
        if np.shape(P0) != (n, n):
            raise ValueError(f"P0 must be {n}×{n}")
        if n_substeps < 1:
            raise ValueError("n_substeps must be ≥ 1")
        self.n_substeps = int(n_substeps)
        # Imported here, when a filter is built: filterpy's package brings scipy, which a
        # session that only reads the configuration (or flies another kind) should not load.
        from filterpy.kalman import ExtendedKalmanFilter

        self.kf = ExtendedKalmanFilter(dim_x=n, dim_z=1)
        self.kf.x = x0.reshape(n, 1).copy()
        self.kf.P = np.array(P0, dtype=float)

    @property
    def x(self) -> np.ndarray:
        """x̂ as a 1-D array (a copy)."""
        return self.kf.x[:, 0].copy()

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self.kf.x = np.asarray(value, dtype=float).reshape(-1, 1).copy()

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def propagate(self, T_out: float, model: Model) -> None:
        """Algorithm 2, lines 4–8: N Euler sub-steps of x̂ and P over T_out seconds."""
        if T_out <= 0:
            return
        h = T_out / self.n_substeps
        x = self.kf.x[:, 0].copy()
        P = self.kf.P
        f, _, _ = model(x)
        for _ in range(self.n_substeps):
            x = x + h * f
            f, A, GQG = model(x)
            AP = A @ P
            P = P + h * (AP + AP.T + GQG)
        self.kf.x = x.reshape(-1, 1)
        self.kf.P = 0.5 * (P + P.T)

    def update(self, y: np.ndarray, c_of_x: np.ndarray, C: np.ndarray, R: np.ndarray,
               residual: Residual | None = None) -> float:
        """Algorithm 2, lines 9–13, through filterpy; returns the NIS (y − c)ᵀ S⁻¹ (y − c).

        `c_of_x` and `C` are c_i(x̂) and ∂c_i/∂x at the prior x̂; `residual` (default y − c)
        lets an angle's innovation be wrapped.
        """
        z = np.asarray(y, dtype=float).reshape(-1, 1)
        hx = np.asarray(c_of_x, dtype=float).reshape(-1, 1)
        C = np.atleast_2d(np.asarray(C, dtype=float))
        R = np.atleast_2d(np.asarray(R, dtype=float))
        self.kf.update(z, HJacobian=lambda _x: C, Hx=lambda _x: hx, R=R,
                       residual=residual if residual is not None else np.subtract)
        nu = self.kf.y
        return float((nu.T @ self.kf.SI @ nu)[0, 0])

    def nees(self, x_true: np.ndarray, angle_indices: tuple[int, ...] = ()) -> float:
        """(x − x̂)ᵀ P⁻¹ (x − x̂), with the listed components' errors wrapped to (−π, π]."""
        e = np.asarray(x_true, dtype=float).reshape(-1) - self.kf.x[:, 0]
        for i in angle_indices:
            e[i] = np.arctan2(np.sin(e[i]), np.cos(e[i]))
        return float(e @ np.linalg.solve(self.kf.P, e))
