"""`sitl report DIR --plots` of a landing session: the descent from truth.csv.

Height above the pad and horizontal distance from its centre against time, and the ground
track (pad frame: x to the pad's front, y to its right), the touchdown marked.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np


def landing_plot(dir_: Path) -> Path:
    """Write DIR/landing.png from DIR/truth.csv; return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(dir_ / "truth.csv", newline="") as f:
        rows = list(csv.reader(f))
    a = np.array(rows[1:], dtype=float)
    t, x, y, z, ground = a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 10]
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    ax0.plot(t, -z, label="height above the pad (m)")
    ax0.plot(t, np.hypot(x, y), label="distance from the pad centre (m)")
    if ground.any():
        ax0.axvline(t[np.argmax(ground > 0)], color="k", lw=0.8, ls="--", label="touchdown")
    ax0.set_xlabel("session time (s)")
    ax0.legend()
    ax0.grid(alpha=0.3)
    ax1.plot(y, x)
    ax1.plot([y[0]], [x[0]], "o", label="start")
    ax1.plot([y[-1]], [x[-1]], "x", label="end")
    ax1.plot([0.0], [0.0], "s", label="pad centre")
    ax1.set_xlabel("y (m, pad right)")
    ax1.set_ylabel("x (m, pad front)")
    ax1.set_aspect("equal", "datalim")
    ax1.legend()
    ax1.grid(alpha=0.3)
    fig.tight_layout()
    out = dir_ / "landing.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def is_landing_truth(path: Path) -> bool:
    """Is this truth.csv a landing session's (`LANDING_TRUTH_COLUMNS`)?"""
    try:
        with open(path, newline="") as f:
            header = f.readline().strip().split(",")
    except OSError:
        return False
    return header[-1:] == ["on_ground"] and header[:1] == ["t_s"]


def partial_landing_table(dir_: Path) -> Any:
    """A killed landing session (no summary.json): where its truth.csv left the vehicle."""
    from rich.table import Table

    with open(dir_ / "truth.csv", newline="") as f:
        rows = list(csv.reader(f))[1:]
    t = Table(title=f"landing session {dir_} · INCOMPLETE (no summary.json): its truth.csv",
              caption="pad frame; the touchdown figures are in summary.json only")
    for c in ("rows", "last t s", "height m", "from the pad centre m", "on the ground"):
        t.add_column(c, justify="right")
    if rows:
        last = [float(v) for v in rows[-1]]
        t.add_row(str(len(rows)), f"{last[0]:.2f}", f"{-last[3]:.3f}",
                  f"{np.hypot(last[1], last[2]):.3f}", "yes" if last[10] else "no")
    return t
