"""Flight plots in the manner of the paper's Figs. 7–10, from a session directory.

`flight_attitude.png` (Fig. 7: ψ, θ, φ), `flight_position.png` (Fig. 8: x–y position from
vision against truth), `flight_velocity.png` (Fig. 9: translational velocities),
`flight_lateral_control.png` (Fig. 10: control signals of the front and left lateral motors,
M5 and M8), plus `flight_altitude.png` and `flight_pwm.png` (all 8 PWMs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tools.logs import load_csv


def _load(dir_: Path) -> tuple[np.ndarray, np.ndarray | None]:
    truth = load_csv(dir_ / "truth.csv")  # a killed session's cut last line is dropped
    fixes_path = dir_ / "fixes.csv"
    fixes = None
    if fixes_path.exists() and fixes_path.stat().st_size > 0:
        f = load_csv(fixes_path, dtype=None, encoding="ascii")
        if f.size > 1:
            fixes = f
    return truth, fixes


def flight_plots(dir_: Path, setpoint: tuple[float, float, float]) -> list[Path]:
    """Write the flight figures; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d, fixes = _load(dir_)
    out: list[Path] = []
    for name, draw in (("flight_attitude.png", _attitude),
                       ("flight_position.png", _position),
                       ("flight_velocity.png", _velocity),
                       ("flight_lateral_control.png", _lateral_control),
                       ("flight_altitude.png", _altitude),
                       ("flight_pwm.png", _pwm)):
        fig = draw(plt, d, fixes, setpoint)
        fig.tight_layout()
        p = dir_ / name
        fig.savefig(p, dpi=100)
        plt.close(fig)
        out.append(p)
    return out


def _attitude(plt, d, fixes, setpoint):  # noqa: ANN001, ANN202 - figure drawers
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for ax, key, label in zip(axes, ("psi_rad", "theta_rad", "phi_rad"),
                              ("yaw ψ", "pitch θ", "roll φ"), strict=True):
        ax.plot(d["t_s"], np.degrees(d[key]))
        ax.set_ylabel(f"{label} (°)")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("Attitude (cf. paper Fig. 7)")
    return fig


def _position(plt, d, fixes, setpoint):  # noqa: ANN001, ANN202
    fig, axes = plt.subplots(2, 1, figsize=(9.5, 5), sharex=True)
    for ax, key, i, label in ((axes[0], "x_m", 0, "x"), (axes[1], "y_m", 1, "y")):
        if fixes is not None:  # under the truth line, so both stay visible
            ax.plot(fixes["exposure_s"], fixes[key], ".", ms=2.5, color="tab:orange",
                    label="vision fix\n(at exposure)")
        ax.plot(d["t_s"], d[key], color="tab:blue", lw=1.0, label="truth")
        ax.axhline(setpoint[i], color="k", lw=0.8, ls="--", label="setpoint")
        ax.set_ylabel(f"{label} (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("Position in the x–y plane (cf. paper Fig. 8)")
    return fig


def _velocity(plt, d, fixes, setpoint):  # noqa: ANN001, ANN202
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for ax, key, label in zip(axes, ("vx_m_s", "vy_m_s", "vz_m_s"), ("ẋ", "ẏ", "ż"),
                              strict=True):
        ax.plot(d["t_s"], d[key])
        ax.set_ylabel(f"{label} (m/s)")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("Translational velocities (cf. paper Fig. 9)")
    return fig


def _lateral_control(plt, d, fixes, setpoint):  # noqa: ANN001, ANN202
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, key, label in ((axes[0], "pwm5_us", "front lateral motor M5"),
                           (axes[1], "pwm8_us", "left lateral motor M8")):
        ax.plot(d["t_s"], d[key])
        ax.set_ylabel("PWM (µs)")
        ax.set_title(label, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Control signals of the lateral motors (cf. paper Fig. 10)")
    return fig


def _altitude(plt, d, fixes, setpoint):  # noqa: ANN001, ANN202
    fig, ax = plt.subplots(figsize=(9.5, 3.2))
    if fixes is not None:
        ax.plot(fixes["exposure_s"], fixes["z_m"], ".", ms=2.5, color="tab:orange",
                label="vision fix\n(at exposure)")
    ax.plot(d["t_s"], d["z_m"], color="tab:blue", lw=1.0, label="truth")
    ax.axhline(setpoint[2], color="k", lw=0.8, ls="--", label="setpoint")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("altitude z (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Altitude")
    return fig


def _pwm(plt, d, fixes, setpoint):  # noqa: ANN001, ANN202
    t = d["t_s"]
    fig, axes = plt.subplots(2, 1, figsize=(9.5, 5.5), sharex=True)
    colours = plt.get_cmap("tab10").colors
    for i, where in enumerate(("front", "right", "rear", "left"), start=1):
        axes[0].plot(t, d[f"pwm{i}_us"], lw=0.9, color=colours[i - 1], label=f"M{i} {where}")
        axes[1].plot(t, d[f"pwm{i + 4}_us"], lw=0.9, color=colours[i + 3],
                     label=f"M{i + 4} {where}")
    axes[0].set_title("main rotors M1–M4", fontsize=9)
    axes[1].set_title("lateral rotors M5–M8", fontsize=9)
    for ax in axes:
        ax.set_ylabel("PWM (µs)")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Motor commands, all 8 rotors")
    return fig
