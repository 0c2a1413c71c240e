"""A token bucket in whole bytes per second, in exact integer arithmetic.

It meters a share of a serial link: tokens (bytes) accrue at `rate_Bps` up to `burst_bytes`;
a frame of n bytes may start when the bucket holds n tokens, and starting it takes them. The
state is kept in micro-bytes (bytes × 10⁶), so with integer µs timestamps every step is exact:
two runs that ask the same questions at the same instants get the same answers, bit for bit
(the uplink scheduler it serves runs in lockstep and in-process sessions alike).
"""

from __future__ import annotations

UB = 1_000_000  # micro-bytes per byte


class TokenBucket:
    """`rate_Bps` bytes/s (whole, > 0) into a bucket of `burst_bytes`; starts full at t = 0."""

    def __init__(self, rate_Bps: int, burst_bytes: int) -> None:
        if int(rate_Bps) != rate_Bps or rate_Bps <= 0:
            raise ValueError(f"rate_Bps must be a whole number > 0, not {rate_Bps!r}")
        if int(burst_bytes) != burst_bytes or burst_bytes <= 0:
            raise ValueError(f"burst_bytes must be a whole number > 0, not {burst_bytes!r}")
        self.rate_Bps = int(rate_Bps)  # = micro-bytes per µs
        self.burst_bytes = int(burst_bytes)
        self._ub = self.burst_bytes * UB  # tokens at `_t_us`, micro-bytes
        self._t_us = 0

    def _level_ub(self, t_us: int) -> int:
        dt = t_us - self._t_us
        if dt <= 0:
            return self._ub
        return min(self.burst_bytes * UB, self._ub + dt * self.rate_Bps)

    def tokens(self, t_us: int) -> float:
        """Bytes available at `t_us` (for reports)."""
        return self._level_ub(t_us) / UB

    def ready_us(self, t_us: int, nbytes: int) -> int | None:
        """The earliest time ≥ `t_us` at which `nbytes` may start (None: never — the frame
        is larger than the bucket)."""
        if nbytes > self.burst_bytes:
            return None
        missing = nbytes * UB - self._level_ub(t_us)
        if missing <= 0:
            return t_us
        return t_us + -(-missing // self.rate_Bps)  # ceil: the first µs with enough tokens

    def take(self, t_us: int, nbytes: int) -> None:
        """Spend `nbytes` at `t_us` (the caller checked `ready_us`)."""
        level = self._level_ub(t_us)
        if level < nbytes * UB:
            raise ValueError(f"{nbytes} bytes at {t_us} µs: only {level / UB:.3f} in the bucket")
        self._ub = level - nbytes * UB
        self._t_us = max(t_us, self._t_us)
