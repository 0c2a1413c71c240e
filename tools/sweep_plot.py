"""The sweep plot: a hover figure against the first grid key, one line per other-key value.

Each point is the median over seeds, the band spans min–max over seeds; crashed runs have no
figure, so they are left out of the statistics, counted in the legend and marked by a dotted
vertical line at their parameter value (never by a point at a y they did not reach).
Two panels: rms_xy (mm) and max tilt (deg).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

PANELS = (("rms_xy_m", 1000.0, "rms_xy [mm]"), ("max_tilt_deg", 1.0, "max tilt [deg]"))


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def plot_sweep(rows: list[dict[str, Any]], keys: list[str], path: Path,
               title: str = "") -> Path:
    """Write the PNG at `path` (needs at least one grid key); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xkey, others = keys[0], keys[1:]
    xs = list(dict.fromkeys(r[xkey] for r in rows))
    numeric = _numeric(xs)
    xpos = {x: (float(x) if numeric else i) for i, x in enumerate(xs)}
    lines: dict[tuple, dict[Any, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        lines[tuple(r[k] for k in others)][r[xkey]].append(r)

    fig, axes = plt.subplots(1, len(PANELS), figsize=(6 * len(PANELS), 4.5), squeeze=False)
    for ax, (metric, scale, label) in zip(axes[0], PANELS, strict=True):
        for i, (line_key, by_x) in enumerate(lines.items()):
            pts = []
            crashed = 0
            crash_x = []
            for x in xs:
                good = [r[metric] * scale for r in by_x.get(x, [])
                        if not r["crashed"] and r[metric] is not None]
                n_crashed = sum(1 for r in by_x.get(x, []) if r["crashed"])
                crashed += n_crashed
                crash_x += [xpos[x]] * min(n_crashed, 1)
                if good:
                    pts.append((xpos[x], np.median(good), min(good), max(good)))
            name = ", ".join(f"{k}={v}" for k, v in zip(others, line_key, strict=True)) or "all"
            if crashed:
                name += f" ({crashed} crashed: dotted)"
            colour = f"C{i % 10}"
            if pts:
                p = np.array(pts)
                ax.plot(p[:, 0], p[:, 1], "o-", color=colour, label=name)
                ax.fill_between(p[:, 0], p[:, 2], p[:, 3], color=colour, alpha=0.2)
            else:
                ax.plot([], [], "o-", color=colour, label=name)
            for x in crash_x:  # crashed: no value to draw, only where (dotted line)
                ax.axvline(x, color=colour, linestyle=":", linewidth=1.5, alpha=0.8)
        ax.set_xlabel(xkey)
        ax.set_ylabel(label + " (median, min–max over seeds)")
        if not numeric:
            ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    if title:
        fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
