"""`runs.csv`: one row per sweep run, written and read back losslessly.

Floats are written with `repr` (the shortest text that parses back to the same double), so a
figure read from the CSV compares *equal* to the one a re-run computes; `None` is an empty
cell, booleans are `true`/`false`.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse(text: str) -> Any:
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def write_runs(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    """Write `rows` (dicts) with `columns` in that order."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in columns])


def read_runs(path: Path) -> list[dict[str, Any]]:
    """Rows of a runs.csv, numbers and booleans parsed back."""
    with open(path, newline="", encoding="utf-8") as f:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(f)]
