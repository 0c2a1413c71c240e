"""Bounded-memory statistics for long sessions: exact histograms, line fits, folded series.

A one-hour session releases the physics task 3.6 million times, sends ~700 000 messages over
its wires and logs 360 000 truth rows. Keeping one Python object (or even one int64) per event
for `timing.json` grows the process by hundreds of MB per hour. The records therefore keep only
a recent window raw; older entries are *folded* into statistics that reproduce what the reports
need from them:

- `IntHistogram` — one count per distinct integer value (release errors and latencies are
  integer µs: on `SimClock` a handful of values, on `WallClock` a few thousand), so the mean,
  percentiles (numpy's default linear interpolation) and max stay exact;
- `LineFit` — the least-squares slope of sample value against sample index from exact integer
  sums (the mean release period, hence the achieved rate, without keeping the starts);
- `FoldingRows` / `FoldingFloats` — a list that keeps its last `keep` entries and folds the
  older ones into per-column histograms (floats are binned at a stated resolution).

Until a series first exceeds twice its window nothing is folded and every consumer sees the
complete raw data, exactly as before (short sessions and the tests of exactness are unchanged).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

#: Raw entries a folding series keeps (it folds the oldest half once it holds twice this).
DEFAULT_KEEP = 4096


#: Mantissa bits of the log-spaced bins: a bin's width is 2^-LOG_BIN_BITS of its value (0.1 %).
LOG_BIN_BITS = 10
_LOG_BIN_EXP_OFFSET = 1100  # keeps codes positive for every float64 exponent


def encode_log_bins(values: np.ndarray) -> np.ndarray:
    """Floats → int64 codes of log-spaced bins 2^-LOG_BIN_BITS wide relative to their value.

    For measured quantities of wide range (host CPU times, errors in metres) a fixed-width
    grid either loses the small values or grows with the data; these bins keep ~0.1 % over
    any range in at most ~1000 bins per factor of 2. 0 → 0; the sign is kept.
    """
    a = np.asarray(values, dtype=float)
    m, e = np.frexp(np.abs(a))  # |a| = m·2^e, 0.5 ≤ m < 1
    scale = 1 << (LOG_BIN_BITS + 1)
    mant = np.minimum(np.floor((m - 0.5) * scale).astype(np.int64), (1 << LOG_BIN_BITS) - 1)
    code = ((e.astype(np.int64) + _LOG_BIN_EXP_OFFSET) << LOG_BIN_BITS) + mant + 1
    code = np.where(a == 0, 0, code)
    return np.where(a < 0, -code, code).astype(np.int64)


def decode_log_bins(codes: np.ndarray) -> np.ndarray:
    """Bin codes of `encode_log_bins` → the centre value of each bin."""
    c = np.asarray(codes, dtype=np.int64)
    k = np.abs(c) - 1
    e = (k >> LOG_BIN_BITS) - _LOG_BIN_EXP_OFFSET
    mant = k & ((1 << LOG_BIN_BITS) - 1)
    m = 0.5 + (mant + 0.5) / (1 << (LOG_BIN_BITS + 1))
    v = np.ldexp(m, e.astype(np.int32))
    return np.where(c == 0, 0.0, np.where(c < 0, -v, v))


class IntHistogram:
    """The exact distribution of integer samples: sorted distinct values and their counts."""

    __slots__ = ("values", "counts", "n", "total", "max")

    def __init__(self) -> None:
        self.values = np.empty(0, dtype=np.int64)
        self.counts = np.empty(0, dtype=np.int64)
        self.n = 0
        self.total = 0  # exact (Python int) sum of the samples
        self.max: int | None = None

    def add(self, samples: Iterable[int] | np.ndarray) -> None:
        """Fold a batch of integer samples in."""
        a = np.asarray(samples, dtype=np.int64)
        if a.size == 0:
            return
        u, c = np.unique(a, return_counts=True)
        self.total += sum(v * k for v, k in zip(u.tolist(), c.tolist(), strict=True))
        if self.values.size:
            allv = np.concatenate([self.values, u])
            allc = np.concatenate([self.counts, c])
            u, inv = np.unique(allv, return_inverse=True)
            c = np.bincount(inv, weights=allc, minlength=u.size).astype(np.int64)
        self.values, self.counts = u, c
        self.n += int(a.size)
        m = int(a.max())
        self.max = m if self.max is None or m > self.max else self.max

    def copy(self) -> IntHistogram:
        """An independent copy (to merge a raw tail in without changing this one)."""
        h = IntHistogram()
        h.values, h.counts = self.values.copy(), self.counts.copy()
        h.n, h.total, h.max = self.n, self.total, self.max
        return h

    def mean(self) -> float | None:
        return self.total / self.n if self.n else None

    def percentile(self, q: float, decode: Callable[[np.ndarray], np.ndarray] | None = None
                   ) -> float | None:
        """numpy's default (linear) percentile of the samples, from the counts.

        With `decode` (e.g. `decode_log_bins`) the stored integers are bin codes: the two
        order statistics are decoded to values before interpolating.
        """
        if not self.n:
            return None
        pos = q / 100.0 * (self.n - 1)
        lo, hi = math.floor(pos), math.ceil(pos)
        cum = np.cumsum(self.counts)
        codes = self.values[np.searchsorted(cum, [lo + 1, hi + 1])]
        v_lo, v_hi = (decode(codes) if decode is not None else codes).tolist()
        return v_lo + (v_hi - v_lo) * (pos - lo)

    def samples(self) -> np.ndarray:
        """Every sample, in increasing order (for histograms: order carries no information)."""
        return np.repeat(self.values, self.counts)

    def nbytes(self) -> int:
        return int(self.values.nbytes + self.counts.nbytes)


class LineFit:
    """Least-squares slope of y against the sample index k = 0, 1, 2, … in exact arithmetic.

    Only Σy and Σk·y are accumulated (as Python ints, relative to the first sample); Σk and
    Σk² follow from n. `slope()` is the exact rational slope rounded once to a float.
    """

    __slots__ = ("n", "y0", "sum_y", "sum_ky")

    def __init__(self) -> None:
        self.n = 0
        self.y0: int | None = None
        self.sum_y = 0
        self.sum_ky = 0

    def add(self, ys: Sequence[int] | np.ndarray) -> None:
        """Append a batch of samples (in order)."""
        vals = [int(v) for v in (ys.tolist() if isinstance(ys, np.ndarray) else ys)]
        if not vals:
            return
        if self.y0 is None:
            self.y0 = vals[0]
        y0, k = self.y0, self.n
        sy = sky = 0
        for i, v in enumerate(vals, start=k):
            d = v - y0
            sy += d
            sky += i * d
        self.sum_y += sy
        self.sum_ky += sky
        self.n += len(vals)

    def merged(self, ys: Sequence[int] | np.ndarray) -> LineFit:
        """A copy with `ys` appended."""
        f = LineFit()
        f.n, f.y0, f.sum_y, f.sum_ky = self.n, self.y0, self.sum_y, self.sum_ky
        f.add(ys)
        return f

    def slope(self) -> float | None:
        """dy/dk, or None with fewer than two samples."""
        n = self.n
        if n < 2:
            return None
        sk = n * (n - 1) // 2
        skk = (n - 1) * n * (2 * n - 1) // 6
        num = n * self.sum_ky - sk * self.sum_y
        den = n * skk - sk * sk
        return num / den


def dist_from_hist(h: IntHistogram, scale: float = 1.0) -> dict[str, float | int | None]:
    """n, mean, p50, p99, max of a histogram's samples times `scale` (None when empty)."""
    if not h.n:
        return {"n": 0, "mean": None, "p50": None, "p99": None, "max": None}
    return {"n": h.n, "mean": float(h.mean()) * scale,  # type: ignore[arg-type]
            "p50": float(h.percentile(50)) * scale,  # type: ignore[arg-type]
            "p99": float(h.percentile(99)) * scale,  # type: ignore[arg-type]
            "max": float(h.max) * scale}  # type: ignore[arg-type]


class FoldingRows(list):
    """A list of equal-length integer rows that folds its oldest rows into histograms.

    It behaves as the list of the most recent rows (all of them until it first holds
    2 × `keep`). Folding maps a block of rows (an n × m int64 array) through `derive` to the
    series worth keeping — e.g. the differences of time-stamp columns, which repeat, where the
    stamps themselves never do — and adds each to its `IntHistogram` in `folded` (None until
    the first fold).
    """

    def __init__(self, derive: Callable[[np.ndarray], list[np.ndarray]],
                 keep: int = DEFAULT_KEEP) -> None:
        super().__init__()
        self.keep = keep
        self.derive = derive
        self.folded: list[IntHistogram] | None = None
        self.folded_n = 0

    def append(self, row: Any) -> None:  # noqa: D102 - list.append, then maybe fold
        super().append(row)
        if len(self) >= 2 * self.keep:
            self.fold(len(self) - self.keep)

    def fold(self, count: int) -> None:
        """Fold the oldest `count` rows into the histograms."""
        series = self.derive(np.asarray(self[:count], dtype=np.int64))
        if self.folded is None:
            self.folded = [IntHistogram() for _ in series]
        for h, v in zip(self.folded, series, strict=True):
            h.add(v)
        self.folded_n += count
        del self[:count]

    def histograms(self) -> list[IntHistogram]:
        """Histograms of the derived series over every row (folded and raw)."""
        hs = [h.copy() for h in self.folded] if self.folded is not None else None
        if len(self):
            series = self.derive(np.asarray(self, dtype=np.int64))
            if hs is None:
                hs = [IntHistogram() for _ in series]
            for h, v in zip(hs, series, strict=True):
                h.add(v)
        return hs or []

    @property
    def count(self) -> int:
        """Every row ever appended (folded or raw)."""
        return self.folded_n + len(self)


class FoldingFloats(list):
    """A list of floats that folds its oldest entries into a log-binned histogram.

    Exact while nothing is folded; afterwards the count, mean, root mean square and max stay
    exact (running sums) and percentiles are good to 0.1 % (`encode_log_bins`), in memory that
    does not grow with the session.
    """

    def __init__(self, keep: int = DEFAULT_KEEP) -> None:
        super().__init__()
        self.keep = keep
        self.folded: IntHistogram | None = None
        self.folded_sum = 0.0
        self.folded_sumsq = 0.0
        self.folded_max = -math.inf

    def append(self, v: float) -> None:  # noqa: D102 - list.append, then maybe fold
        super().append(v)
        if len(self) >= 2 * self.keep:
            self.fold(len(self) - self.keep)

    def fold(self, count: int) -> None:
        """Fold the oldest `count` values into the histogram and the running sums."""
        a = np.asarray(self[:count], dtype=float)
        if self.folded is None:
            self.folded = IntHistogram()
        self.folded.add(encode_log_bins(a))
        self.folded_sum += float(a.sum())
        self.folded_sumsq += float((a * a).sum())
        self.folded_max = max(self.folded_max, float(a.max()))
        del self[:count]

    @property
    def count(self) -> int:
        """Every value ever appended (folded or raw)."""
        return (self.folded.n if self.folded is not None else 0) + len(self)

    def figures(self) -> dict[str, float | int | None]:
        """n, mean, rms, p50, p99, max over every value (nan figures when empty)."""
        raw = np.asarray(self, dtype=float)
        if self.folded is None:
            if raw.size == 0:
                return {"n": 0, "mean": math.nan, "rms": math.nan, "p50": math.nan,
                        "p99": math.nan, "max": math.nan}
            return {"n": int(raw.size), "mean": float(raw.mean()),
                    "rms": float(np.sqrt(np.mean(raw**2))),
                    "p50": float(np.percentile(raw, 50)), "p99": float(np.percentile(raw, 99)),
                    "max": float(raw.max())}
        h = self.folded.copy()
        h.add(encode_log_bins(raw))
        n = h.n
        s = self.folded_sum + float(raw.sum())
        ss = self.folded_sumsq + float((raw * raw).sum())
        mx = max(self.folded_max, float(raw.max()) if raw.size else -math.inf)
        return {"n": n, "mean": s / n, "rms": math.sqrt(ss / n),
                "p50": float(h.percentile(50, decode_log_bins)),  # type: ignore[arg-type]
                "p99": float(h.percentile(99, decode_log_bins)),  # type: ignore[arg-type]
                "max": mx}


class HoverAccumulator:
    """The hover figures of a flight (`tools.hover_figures`) accumulated row by row.

    Same definitions as the array version, in O(1) memory: rms_xy / rms_z of the position
    error over t ≥ `settle_window_s` (over the whole flight if it is shorter), settle time =
    the first time after which the error stays within `tolerance_m` to the end (None if the
    last row is outside), max tilt acos(cos θ cos φ) over the flight, final position. Sums run
    in row order, so figures may differ from numpy's pairwise sums in the last bits.
    """

    def __init__(self, setpoint: Sequence[float], settle_window_s: float,
                 tolerance_m: float) -> None:
        self.setpoint = tuple(float(v) for v in setpoint)
        self.window_s = float(settle_window_s)
        self.tol = float(tolerance_m)
        self.n = 0
        self.first_t: float | None = None
        # [count, Σ(ex² + ey²), Σez²] over the window and over the whole flight
        self.win = [0, 0.0, 0.0]
        self.all = [0, 0.0, 0.0]
        self.ever_outside = False
        self.last_outside = False
        self.settle_candidate: float | None = None
        self.max_tilt_deg = -math.inf
        self.final: tuple[float, float, float] | None = None

    def add(self, t_s: float, pos: Sequence[float], theta: float, phi: float) -> None:
        """One truth row: time, position, pitch and roll."""
        sx, sy, sz = self.setpoint
        ex, ey, ez = pos[0] - sx, pos[1] - sy, pos[2] - sz
        if self.first_t is None:
            self.first_t = t_s
        self.n += 1
        xy, zz = ex * ex + ey * ey, ez * ez
        a = self.all
        a[0] += 1
        a[1] += xy
        a[2] += zz
        if t_s >= self.window_s:
            w = self.win
            w[0] += 1
            w[1] += xy
            w[2] += zz
        if math.sqrt(xy + zz) > self.tol:
            self.ever_outside = self.last_outside = True
        elif self.last_outside:
            self.settle_candidate = t_s
            self.last_outside = False
        c = max(-1.0, min(1.0, math.cos(theta) * math.cos(phi)))
        tilt = math.degrees(math.acos(c))
        if tilt > self.max_tilt_deg:
            self.max_tilt_deg = tilt
        self.final = (float(pos[0]), float(pos[1]), float(pos[2]))

    def figures(self) -> dict[str, Any]:
        """The `hover` block of summary.json."""
        if self.n == 0:
            return {"settle_time_s": None, "rms_xy_m": math.nan, "rms_z_m": math.nan,
                    "max_tilt_deg": math.nan, "final_position_m": [math.nan] * 3,
                    "rms_from_s": None, "settle_window_s": self.window_s,
                    "settle_tolerance_m": self.tol}
        s = self.win if self.win[0] else self.all
        # Where the rms window starts: the settle window, or (a flight shorter than it) the
        # first row — then the rms includes the initial transient (summary readers say so).
        rms_from = self.window_s if self.win[0] else self.first_t
        if not self.ever_outside:
            settle = self.first_t
        elif self.last_outside:
            settle = None
        else:
            settle = self.settle_candidate
        return {"settle_time_s": settle, "rms_xy_m": math.sqrt(s[1] / s[0]),
                "rms_z_m": math.sqrt(s[2] / s[0]), "max_tilt_deg": self.max_tilt_deg,
                "final_position_m": list(self.final or ()), "rms_from_s": rms_from,
                "settle_window_s": self.window_s, "settle_tolerance_m": self.tol}


class AxisErrors:
    """Per-axis error statistics (rms, max |e|, count) in O(1) memory — e.g. MCU1's attitude
    estimate against truth (summary.json `attitude_error_deg`)."""

    def __init__(self, axes: Sequence[str]) -> None:
        self.axes = tuple(axes)
        self.n = 0
        self._sq = [0.0] * len(self.axes)
        self._max = [0.0] * len(self.axes)

    def add(self, errors: Sequence[float]) -> None:
        self.n += 1
        for k, e in enumerate(errors):
            a = abs(e)
            self._sq[k] += a * a
            if a > self._max[k]:
                self._max[k] = a

    def figures(self, scale: float = 1.0) -> dict[str, dict[str, float | None]]:
        """{axis: {rms, max}} × `scale` (None before any sample)."""
        if self.n == 0:
            return {ax: {"rms": None, "max": None} for ax in self.axes}
        return {ax: {"rms": math.sqrt(self._sq[k] / self.n) * scale,
                     "max": self._max[k] * scale} for k, ax in enumerate(self.axes)}
