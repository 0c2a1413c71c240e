"""The paper's four panels for each of Table 2's cases (seed 001, Figs. 7–13), as PNGs.

For every case config: (a) the position error, (b) the orientation error, (c) the image-feature
error (Δx_n, Δy_n, Δa_n, Δα) and (d) the landmarks' image trajectories, from a run of
tools.ibvs_harness; and one row per case of the outcome table (firmware_sim.ozawa_outcomes) on
stdout, the README's table. `session_plots` draws the same panels for a `sitl run` session's
directory (`sitl report DIR --plots`).

    .venv/bin/python -m tools.ozawa_figures                      # configs/ozawa/case*.toml
    .venv/bin/python -m tools.ozawa_figures configs/ozawa/case3.toml --out /tmp/figs
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from firmware_sim.ozawa_outcomes import TABLE_HEADER, outcome  # noqa: E402
from firmware_sim.ozawa_session_probe import session_log  # noqa: E402
from protocol.config import ConfigError  # noqa: E402
from tools.ibvs_harness import (  # noqa: E402
    IbvsCase,
    IbvsLog,
    case_from_table,
    goal_image,
    load_case,
    run_case,
)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "docs" / "figures" / "seed001"


def draw(case: IbvsCase, log: IbvsLog, path: Path) -> None:
    """Write the four panels of one run to `path`."""
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    t = log.t_s
    a, b, c, d = ax[0, 0], ax[0, 1], ax[1, 0], ax[1, 1]
    for i, lab in enumerate(("x", "y", "z")):
        a.plot(t, log.position_error_m[:, i], label=lab)
    a.set(title="(a) position error", xlabel="time (s)", ylabel="m")
    o = np.degrees(log.orientation_error_rad)
    for i, lab in enumerate(("θ1 roll", "θ2 pitch", "θ3 yaw")):
        b.plot(t, o[:, i], label=lab)
    b.set(title="(b) orientation error", xlabel="time (s)", ylabel="deg")
    for i, lab in enumerate(("Δx_n (m)", "Δy_n (m)", "Δa_n (m)", "Δα (rad)")):
        c.plot(t, log.ds[:, i], label=lab)
    c.set(title="(c) image-feature error", xlabel="time (s)")
    uv = log.frame_uv
    uv_goal = goal_image(case)
    for i in range(uv.shape[1]):
        line, = d.plot(uv[:, i, 0], uv[:, i, 1], lw=1)
        d.plot(uv[0, i, 0], uv[0, i, 1], "o", color=line.get_color(), ms=4)
        d.plot(uv_goal[i, 0], uv_goal[i, 1], "x", color=line.get_color(), ms=8)
    cam = case.vision.camera
    d.add_patch(plt.Rectangle((-0.5, -0.5), cam.width, cam.height, fill=False, ls="--",
                              color="grey", label=f"{cam.width}×{cam.height} sensor"))
    d.set(title="(d) image trajectories (o start, × desired)", xlabel="u (px)",
          ylabel="v (px)")
    d.invert_yaxis()
    d.set_aspect("equal", adjustable="datalim")
    for axis in (a, b, c, d):
        axis.grid(True, alpha=0.4)
        axis.legend(fontsize=8, loc="best")
    status = "" if log.outcome == "completed" else f" — STOPPED: {log.outcome}"
    fig.suptitle(f"{case.name}: ({case.plant.d1:g}, {case.plant.d2:g}) kg/m, kg·m²/rad²; "
                 f"γ = {case.gains.gamma:g}; {case.vision.period_us / 1000:g} ms images; "
                 f"noise {case.vision.noise_px:g} px; c1 = {case.plant.c1:g} N·s/m; "
                 f"law {case.law.derotate}{status}", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def session_plots(dir_: Path, summary: dict) -> list[Path]:
    """`sitl report --plots` of a seed-001 session: the four panels from its truth.csv and
    image_points.csv (at the truth rate), the case from its summary.json."""
    case = case_from_table(summary["case"])
    log = session_log(dir_, case.goal, summary["flight"]["ended"])
    path = dir_ / "ozawa_panels.png"
    draw(case, log, path)
    return [path]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", type=Path,
                    help="case TOMLs (default: configs/ozawa/case*.toml)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="directory for the PNGs")
    ap.add_argument("--duration", type=float, default=None, help="override duration_s")
    args = ap.parse_args(argv)
    paths = args.configs or sorted((ROOT / "configs" / "ozawa").glob("case*.toml"))
    try:
        cases = [load_case(p) for p in paths]
        if args.duration is not None:
            if not args.duration > 0:
                raise ConfigError("--duration", "must be > 0", "flag")
            cases = [replace(c, duration_s=args.duration) for c in cases]
    except ConfigError as e:
        print(f"ozawa_figures: {e}", file=sys.stderr)
        return 2
    print(TABLE_HEADER)
    for case in cases:
        log = run_case(case)
        draw(case, log, args.out / f"{case.name}.png")
        print(outcome(log, case).row(), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
