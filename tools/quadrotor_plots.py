"""`sitl report --plots` of a quadrotor session (seed 002): tracking and the EKF's states.

`tracking.png`: the vehicle's and the target's ground tracks (truth.csv) and the horizontal
error |vehicle − target| against time, with the RMS after convergence; `ekf_states.png`:
each of the EKF's nine states x̂ with its ±3σ band (√diag P) against the true relative state
the probe computed (ekf.csv), and the NEES against its χ²₉ 99 % bounds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from firmware_sim.quadrotor.probe import EKF_STATES
from tools.logs import load_csv

#: χ²₉ 0.5 % and 99.5 % points: one NEES sample of a consistent filter lies between them 99 %
#: of the time.
CHI2_9_BOUNDS = (1.735, 23.589)
LABELS = ("p_x (m)", "p_y (m)", "p_z (m)", "ṗ_x (m/s)", "ṗ_y (m/s)", "ṗ_z (m/s)", "φ (°)",
          "θ (°)", "ψ̃ (°)")


def is_tracking_truth(path: Path) -> bool:
    """Is this truth.csv a target-following session's (it logs the target)?"""
    with open(path, encoding="ascii") as f:
        return "target_north_m" in f.readline().split(",")


def _save(fig, path: Path, out: list[Path]) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    out.append(path)


def tracking_plot(dir_: Path, converged_after_s: float, plt, out: list[Path]) -> None:
    d = load_csv(dir_ / "truth.csv")
    t = d["t_s"]
    err = np.hypot(d["north_m"] - d["target_north_m"], d["east_m"] - d["target_east_m"])
    after = t >= converged_after_s
    rms = float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else float("nan")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    a1.plot(d["target_east_m"], d["target_north_m"], "-", color="tab:orange", lw=2.5,
            label="target (ground robot)")
    a1.plot(d["east_m"], d["north_m"], "-", color="tab:blue", lw=1, label="quadrotor")
    a1.set_xlabel("east (m)")
    a1.set_ylabel("north (m)")
    a1.set_aspect("equal", adjustable="datalim")
    a1.legend(fontsize=8)
    a1.set_title("ground tracks (truth)")
    a2.plot(t, err * 100)
    a2.axvline(converged_after_s, color="grey", ls=":", lw=1)
    a2.set_xlabel("time (s)")
    a2.set_ylabel("horizontal error (cm)")
    a2.set_title(f"|vehicle − target|: RMS after {converged_after_s:g} s = {rms * 100:.1f} cm")
    a2.grid(True, alpha=0.3)
    _save(fig, dir_ / "tracking.png", out)
    plt.close(fig)


def ekf_plot(dir_: Path, plt, out: list[Path]) -> None:
    d = load_csv(dir_ / "ekf.csv")
    t = d["t_s"]
    fig, axes = plt.subplots(5, 2, figsize=(11, 11), sharex=True)
    for i, (name, label) in enumerate(zip(EKF_STATES, LABELS, strict=True)):
        ax = axes.flat[i]
        scale = np.degrees(1.0) if label.endswith("(°)") else 1.0
        x, s, x_true = (d[f"{name}_{k}"] * scale for k in ("hat", "sigma", "true"))
        ax.fill_between(t, x - 3 * s, x + 3 * s, color="tab:blue", alpha=0.2, label="x̂ ± 3σ")
        ax.plot(t, x, color="tab:blue", lw=1, label="x̂")
        ax.plot(t, x_true, color="k", lw=0.8, ls="--", label="truth")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc="upper right")
    ax = axes.flat[9]
    ax.semilogy(t, d["nees"], lw=0.8)
    for b in CHI2_9_BOUNDS:
        ax.axhline(b, color="red", ls=":", lw=1)
    ax.set_ylabel("NEES (χ²₉ 99 %)")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("EKF states (Algorithm 2) ± 3σ against truth")
    _save(fig, dir_ / "ekf_states.png", out)
    plt.close(fig)


def quadrotor_plots(dir_: Path, converged_after_s: float) -> list[Path]:
    """Write tracking.png and (when the EKF ran) ekf_states.png; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out: list[Path] = []
    tracking_plot(dir_, converged_after_s, plt, out)
    ekf = dir_ / "ekf.csv"
    if ekf.exists() and len(ekf.read_text().splitlines()) > 2:
        ekf_plot(dir_, plt, out)
    return out
