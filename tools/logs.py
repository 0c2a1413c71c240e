"""Readers for a session's logs that tolerate a cut-off end (a killed session).

A session killed with SIGKILL leaves `truth.csv`, `fixes.csv` and `modem.tlog` complete up to
their last flush (at most 100 ms of session time before the kill, docs/durable_logs.md), but
the last line or record may be cut short where the OS received part of a buffer. These readers
keep every complete line/record and drop only such a tail; `partial_report` summarises what a
directory without `summary.json` still holds, for `sitl report`.
"""

from __future__ import annotations

import io
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from protocol.tlog import TlogReader


def complete_lines(path: Path) -> tuple[str, int]:
    """The text of `path` up to its last complete, well-formed line, and the lines dropped.

    A line is dropped when it does not end in a newline, or has a different number of fields
    from the header (the end of a buffer written while the process was killed).
    """
    text = path.read_text(encoding="ascii", errors="replace")
    lines = text.split("\n")
    tail = lines.pop()  # "" when the file ends with a newline, else a cut line
    dropped = 1 if tail else 0
    if lines:
        n = lines[0].count(",")
        while len(lines) > 1 and lines[-1].count(",") != n:
            lines.pop()
            dropped += 1
    return "".join(line + "\n" for line in lines), dropped


def load_csv(path: Path, **genfromtxt: Any) -> np.ndarray:
    """A session CSV (truth.csv, fixes.csv) as a numpy structured array, cut tail dropped."""
    text, _ = complete_lines(path)
    opts: dict[str, Any] = {"delimiter": ",", "names": True}
    opts.update(genfromtxt)
    return np.atleast_1d(np.genfromtxt(io.StringIO(text), **opts))


def tlog_contents(path: Path) -> dict[str, Any]:
    """Records, message counts, last stamp and bytes left unread (a cut last frame) of a tlog."""
    reader = TlogReader(path)
    kinds: Counter[str] = Counter()
    last = None
    for stamp, msg in reader:
        kinds[msg.get_type()] += 1
        last = stamp
    return {"records": sum(kinds.values()), "bad_frames": reader.bad_frames,
            "unread_bytes": reader.unread_bytes, "last_stamp_s": None if last is None
            else last / 1e6, "messages": dict(kinds.most_common())}


def partial_report(dir_: Path, setpoint: tuple[float, float, float] | None = None,
                   settle_window_s: float = 10.0, tolerance_m: float = 0.05) -> dict[str, Any]:
    """What an unfinished session directory holds: truth span and hover figures so far,
    fixes, and the modem tlog's contents."""
    from tools.hover_figures import hover_figures

    out: dict[str, Any] = {"dir": str(dir_)}
    truth_path = dir_ / "truth.csv"
    if truth_path.exists():
        _, dropped = complete_lines(truth_path)
        d = load_csv(truth_path)
        rows = int(d.size) if d.dtype.names else 0
        out["truth"] = {"rows": rows, "cut_lines": dropped,
                        "first_s": float(d["t_s"][0]) if rows else None,
                        "last_s": float(d["t_s"][-1]) if rows else None}
        if rows and setpoint is not None and {"x_m", "psi_rad"} <= set(d.dtype.names):  # hover
            pos = np.column_stack([d["x_m"], d["y_m"], d["z_m"]])
            euler = np.column_stack([d["psi_rad"], d["theta_rad"], d["phi_rad"]])
            out["hover"] = hover_figures(d["t_s"], pos, euler, setpoint, settle_window_s,
                                         tolerance_m)
    fixes_path = dir_ / "fixes.csv"
    if fixes_path.exists():
        f = load_csv(fixes_path, dtype=None, encoding="ascii")
        n = int(f.size) if f.dtype.names else 0
        out["fixes"] = {"rows": n, "last_received_s": float(f["received_s"][-1]) if n else None}
    tlog_path = dir_ / "modem.tlog"
    if tlog_path.exists():
        out["modem_tlog"] = tlog_contents(tlog_path)
    return out


def last_truth_time_s(path: Path) -> float:
    """The session time of the last complete truth.csv row (0.0 without any)."""
    try:
        text, _ = complete_lines(path)
    except OSError:
        return 0.0
    lines = text.splitlines()
    try:
        return float(lines[-1].split(",", 1)[0]) if len(lines) > 1 else 0.0
    except ValueError:
        return 0.0
