"""A CSV log of one session (truth.csv, ekf.csv, …): a header, then rows of floats.

Rows go through Python's buffer and are handed to the OS on `flush` (the vehicle's
`log_flush` task, every 100 ms of session time), so a killed process leaves every row but the
last ≤ 100 ms (docs/durable_logs.md). With no path nothing is written.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


class CsvLog:
    """One CSV file (or nothing, with `path` None)."""

    def __init__(self, path: Path | None, columns: Iterable[str]) -> None:
        self.f = open(path, "w", encoding="ascii", newline="") if path else None
        if self.f:
            self.f.write(",".join(columns) + "\n")

    def row(self, values: Iterable[float]) -> None:
        """One row, every value as a float's repr (exact round trip)."""
        if self.f:
            self.f.write(",".join(repr(float(v)) for v in values) + "\n")

    def line(self, text: str) -> None:
        """One row already formatted (without its newline)."""
        if self.f:
            self.f.write(text + "\n")

    def flush(self) -> None:
        """Hand the buffered rows to the OS (no fsync)."""
        if self.f:
            self.f.flush()

    def close(self) -> None:
        if self.f:
            self.f.close()
            self.f = None
