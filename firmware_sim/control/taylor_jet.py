"""Truncated Taylor series ("jets") for the flatness controller's feed-forward derivatives.

A jet of order K holds the Taylor coefficients c_k = f⁽ᵏ⁾(t)/k!, k = 0..K, of a scalar signal.
Arithmetic and the few elementary functions the flatness inversion Φ of seed 003 (§5.3) uses
(√, sin, cos, asin, atan2) propagate them exactly by the standard recurrences, so the first
three time derivatives of (Θ_d, T_d) = Φ(v_p, ψ_d) follow from those of v_p and ψ_d without
symbolic differentiation or finite differences.

Coefficients are plain Python floats: for K ≤ 3 that is several times faster than numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

_FACT = [1.0, 1.0, 2.0, 6.0, 24.0, 120.0, 720.0]


class Jet:
    """Taylor coefficients (c_0, …, c_K) of a scalar function of time."""

    __slots__ = ("c",)

    def __init__(self, coeffs: Iterable[float]) -> None:
        self.c = list(coeffs)

    @classmethod
    def from_derivatives(cls, derivs: Iterable[float]) -> Jet:
        """Jet from (f, f', f'', …): c_k = f⁽ᵏ⁾/k!."""
        return cls(float(d) / _FACT[k] for k, d in enumerate(derivs))

    @classmethod
    def const(cls, value: float, order: int) -> Jet:
        return cls([float(value)] + [0.0] * order)

    @property
    def order(self) -> int:
        return len(self.c) - 1

    def derivatives(self) -> list[float]:
        """(f, f', f'', …) = k!·c_k."""
        return [v * _FACT[k] for k, v in enumerate(self.c)]

    def __add__(self, other) -> Jet:
        if isinstance(other, Jet):
            return Jet([a + b for a, b in zip(self.c, other.c, strict=True)])
        return Jet([self.c[0] + float(other)] + self.c[1:])

    __radd__ = __add__

    def __sub__(self, other) -> Jet:
        if isinstance(other, Jet):
            return Jet([a - b for a, b in zip(self.c, other.c, strict=True)])
        return Jet([self.c[0] - float(other)] + self.c[1:])

    def __rsub__(self, other) -> Jet:
        return Jet([float(other) - self.c[0]] + [-v for v in self.c[1:]])

    def __neg__(self) -> Jet:
        return Jet([-v for v in self.c])

    def __mul__(self, other) -> Jet:
        if not isinstance(other, Jet):
            f = float(other)
            return Jet([v * f for v in self.c])
        a, b = self.c, other.c
        n = len(a)
        if n == 4:  # the controller's order: the Cauchy product written out
            a0, a1, a2, a3 = a
            b0, b1, b2, b3 = b
            return Jet([a0 * b0, a0 * b1 + a1 * b0, a0 * b2 + a1 * b1 + a2 * b0,
                        a0 * b3 + a1 * b2 + a2 * b1 + a3 * b0])
        return Jet([sum(a[j] * b[k - j] for j in range(k + 1)) for k in range(n)])

    __rmul__ = __mul__

    def __truediv__(self, other) -> Jet:
        if not isinstance(other, Jet):
            f = float(other)
            return Jet([v / f for v in self.c])
        a, b = self.c, other.c
        c: list[float] = []
        for k in range(len(a)):
            c.append((a[k] - sum(b[j] * c[k - j] for j in range(1, k + 1))) / b[0])
        return Jet(c)

    def __rtruediv__(self, other) -> Jet:
        return Jet.const(float(other), self.order) / self


def _deriv(a: list[float]) -> list[float]:
    """Coefficients of f' (one order lower)."""
    return [k * a[k] for k in range(1, len(a))]


def _integrate(c0: float, da: list[float]) -> Jet:
    """Jet of f with f(t) = c0 and f' given by the coefficients da."""
    return Jet([c0] + [d / (k + 1) for k, d in enumerate(da)])


def sqrt(a: Jet) -> Jet:
    if a.c[0] <= 0.0:
        raise ValueError("sqrt of a jet needs a positive value")
    c = [math.sqrt(a.c[0])]
    for k in range(1, len(a.c)):
        c.append((a.c[k] - sum(c[j] * c[k - j] for j in range(1, k))) / (2.0 * c[0]))
    return Jet(c)


def sin_cos(a: Jet) -> tuple[Jet, Jet]:
    """(sin a, cos a): s' = c·a', c' = −s·a'."""
    s, c = [math.sin(a.c[0])], [math.cos(a.c[0])]
    for k in range(1, len(a.c)):
        s.append(sum(j * a.c[j] * c[k - j] for j in range(1, k + 1)) / k)
        c.append(-sum(j * a.c[j] * s[k - j] for j in range(1, k + 1)) / k)
    return Jet(s), Jet(c)


def asin(a: Jet) -> Jet:
    """asin a: y' = a'/√(1 − a²)."""
    y0 = math.asin(max(-1.0, min(1.0, a.c[0])))
    if a.order == 0:
        return Jet([y0])
    u = 1.0 / sqrt(1.0 - a * a)
    return _integrate(y0, (Jet(_deriv(a.c)) * Jet(u.c[:-1])).c)


def atan2(y: Jet, x: Jet) -> Jet:
    """atan2(y, x): θ' = (x y' − y x')/(x² + y²)."""
    th0 = math.atan2(y.c[0], x.c[0])
    if y.order == 0:
        return Jet([th0])
    xs, ys = Jet(x.c[:-1]), Jet(y.c[:-1])
    w = (xs * Jet(_deriv(y.c)) - ys * Jet(_deriv(x.c))) / (xs * xs + ys * ys)
    return _integrate(th0, w.c)
