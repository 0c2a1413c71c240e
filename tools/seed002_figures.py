"""The figures and numbers of docs/seed002_quadrotor.md, regenerated from the library.

    .venv/bin/python -m tools.seed002_figures [--out docs/figures] [--no-rotorpy]

Writes seed002_steps.png, seed002_tracking.png, seed002_ekf_states.png,
seed002_consistency.png and (when RotorPy's venv can be built) seed002_rotorpy.png, and prints
every figure quoted in the document. All runs are seeded: the output repeats exactly.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from firmware_sim.control.successive_loops import design_gains, dominant_damping  # noqa: E402
from firmware_sim.vehicle.ground_robot import circle, step_turn, straight  # noqa: E402
from firmware_sim.vehicle.quadrotor_params import hummingbird  # noqa: E402
from firmware_sim.vehicle.quadrotor_sensors import quadrotor_imu_params  # noqa: E402
from tools.quadrotor_harness import HarnessConfig, run  # noqa: E402

H = 6.0
CAL_IMU = quadrotor_imu_params(gyro_bias_dps=0.0, gyro_scale_error=0.0, accel_bias_m_s2=0.0,
                               accel_scale_error=0.0)
MATCHED = dict(imu=CAL_IMU, q_position=1e-7, q_velocity=1e-6, q_attitude=1e-9, q_heading=1e-9)


def _step(axis: int, size: float):
    def sp(t: float) -> tuple[float, float, float]:
        p = [0.0, 0.0, -H]
        if t >= 1.0:
            p[axis] += size
        return (p[0], p[1], p[2])
    return sp


def _metrics(t: np.ndarray, y: np.ndarray, final: float) -> tuple[float, float]:
    r = (y - y[0]) / (final - y[0])
    out = np.nonzero(np.abs(r - 1) > 0.02)[0]
    return max(0.0, (r[t >= 1].max() - 1) * 100), float(t[out[-1]] - 1.0)


def steps(out: Path) -> None:
    prm = hummingbird()
    g = design_gains(prm)
    Jz = prm.inertia_kg_m2[2]
    print("gains (k_p, k_d, k_i, limit):")
    for name in ("roll", "pitch", "yaw", "x", "y", "z"):
        gg = getattr(g, name)
        b = {"roll": 1 / prm.inertia_kg_m2[0], "pitch": 1 / prm.inertia_kg_m2[1],
             "yaw": 1 / Jz}.get(name, 1.0)
        print(f"  {name:5s} {gg.kp:.4g} {gg.kd:.4g} {gg.ki:.4g} {gg.limit:.4g}  "
              f"ω_n {math.sqrt(b * gg.kp):.3g} rad/s  dominant ζ {dominant_damping(gg, b):.3f}")
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    cases = [("x (north) step 2 m", 0, 2.0, g.x.kp, g.x.kd),
             ("y (east) step 2 m", 1, 2.0, g.y.kp, g.y.kd),
             ("z step 2 m (climb)", 2, -2.0, g.z.kp, g.z.kd),
             ("relative heading step 0.5 rad", 8, 0.5, g.yaw.kp / Jz, g.yaw.kd / Jz)]
    print("steps (truth in the loop): overshoot %, 2 % settling s, linear prediction s")
    for ax, (title, axis, size, kp, kd) in zip(axes.flat, cases, strict=True):
        if axis == 8:
            log = run(HarnessConfig(estimator="truth"), 5.0, seed=1,
                      heading_setpoint=lambda t: 0.5 if t >= 1 else 0.0)
        else:
            log = run(HarnessConfig(estimator="truth"), 8.0, seed=1, setpoint=_step(axis, size))
        y = log.x_true[:, axis]
        tl, yl = signal.step(signal.lti([kp], [1, kd, kp]), T=np.linspace(0, log.t_s[-1] - 1, 2000))
        os_, ts = _metrics(log.t_s, y, y[0] + size)
        ts_lin = float(tl[np.nonzero(np.abs(yl - 1) > 0.02)[0][-1]])
        print(f"  {title:30s} {os_:5.2f} {ts:5.2f} {ts_lin:5.2f}")
        ax.plot(log.t_s, y - y[0], label="plant + successive loops")
        ax.plot(tl + 1.0, size * yl, "--", label="linear PD, ζ = 0.9")
        ax.set_title(f"{title}: overshoot {os_:.1f} %, settles {ts:.2f} s")
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend()
    fig.tight_layout()
    fig.savefig(out / "seed002_steps.png", dpi=110)
    print("1 m climb to 7 m, EKF in the loop: overshoot %, mean and RMS height error after 8 s")
    for src in ("estimate", "image"):
        lg = run(HarnessConfig(altitude_source=src), 12.0, seed=2,
                 setpoint=lambda t: (0.0, 0.0, -H if t < 1.0 else -H - 1.0))
        h = -lg.position_ned[:, 2]
        os_, _ = _metrics(lg.t_s, h, H + 1.0)
        e = h[lg.t_s > 8.0] - H - 1.0
        print(f"  u_z from {src:8s}: {os_:5.2f} %  {e.mean() * 100:+.1f} cm  "
              f"{np.sqrt(np.mean(e ** 2)) * 100:.1f} cm")
    plt.close(fig)


def tracking(out: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6))
    print("tracking (EKF in the loop, 20 s, RMS horizontal error after 5 s):")
    results = {}
    for name, robot in (("straight 1 m/s", straight(1.0)), ("5 m circle, 1 m/s",
                                                             circle(1.0, 5.0)),
                        ("step turn 90°", step_turn(1.0, 5.0, math.pi / 2, 0.4))):
        for label, cfg in (("default IMU", HarnessConfig()),
                           ("calibrated IMU", HarnessConfig(imu=CAL_IMU)),
                           ("seed's f (no v1 rotation)", HarnessConfig(rotating_frame=False)),
                           ("no feed-forward", HarnessConfig(feedforward=False))):
            log = run(cfg, 20.0, seed=5, robot=robot)
            e = log.horizontal_error()
            rms = float(np.sqrt(np.mean(e[log.t_s > 5] ** 2)))
            results[(name, label)] = (log, rms)
            print(f"  {name:18s} {label:26s} {rms:6.3f} m  max {e[log.t_s > 5].max():.3f} m")
    log, rms = results[("5 m circle, 1 m/s", "default IMU")]
    ax = axes[0]
    ax.plot(log.target_ne[:, 1], log.target_ne[:, 0], label="robot (target)")
    ax.plot(log.position_ned[:, 1], log.position_ned[:, 0], "--", label="quadrotor")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"5 m circle at 1 m/s, EKF in the loop: RMS {rms * 100:.1f} cm")
    ax.legend(loc="lower right")
    for ax, name in ((axes[1], "5 m circle, 1 m/s"), (axes[2], "straight 1 m/s")):
        for label in ("default IMU", "calibrated IMU", "seed's f (no v1 rotation)"):
            lg, r = results[(name, label)]
            ax.plot(lg.t_s, lg.horizontal_error() * 100, label=f"{label} ({r * 100:.1f} cm)")
        ax.set_title(f"{name}: horizontal error")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("cm")
        ax.set_ylim(0, 60)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "seed002_tracking.png", dpi=110)
    plt.close(fig)
    print("gyro bias → tracking RMS (5 m circle):")
    for bias in (0.0, 0.02, 0.05, 0.1):
        rms = []
        for seed in (5, 6, 7):
            lg = run(HarnessConfig(imu=quadrotor_imu_params(gyro_bias_dps=bias)), 20.0, seed=seed,
                     robot=circle(1.0, 5.0))
            rms.append(np.sqrt(np.mean(lg.horizontal_error()[lg.t_s > 5] ** 2)))
        print(f"  {bias:.2f} °/s: {np.mean(rms) * 100:.1f} cm (3 seeds)")
    # EKF states against the truth, ±3σ.
    log = run(HarnessConfig(**MATCHED), 20.0, seed=5, robot=circle(1.0, 5.0))
    names = ["p_x (m)", "p_y (m)", "p_z (m)", "ṗ_x (m/s)", "ṗ_y (m/s)", "ṗ_z (m/s)", "φ (rad)",
             "θ (rad)", "ψ̃ (rad)"]
    fig, axes = plt.subplots(3, 3, figsize=(13, 8), sharex=True)
    for i, ax in enumerate(axes.flat):
        s3 = 3 * np.sqrt(log.P_diag[:, i])
        ax.fill_between(log.t_s, log.x_hat[:, i] - s3, log.x_hat[:, i] + s3, alpha=0.3,
                        label="x̂ ± 3σ")
        ax.plot(log.t_s, log.x_hat[:, i], lw=0.8, label="x̂")
        ax.plot(log.t_s, log.x_true[:, i], "k--", lw=0.8, label="truth")
        ax.set_title(names[i])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[2]:
        ax.set_xlabel("t (s)")
    fig.suptitle("EKF states on the 5 m circle (calibrated IMU, matched noise), truth dashed")
    fig.tight_layout()
    fig.savefig(out / "seed002_ekf_states.png", dpi=110)
    plt.close(fig)


def consistency(out: Path) -> None:
    M = 8
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    lo, hi = chi2.ppf([0.005, 0.995], 9 * M) / M
    print(f"consistency, {M} runs × 5 s on the 5 m circle, ANEES 99 % bounds [{lo:.2f}, {hi:.2f}]")
    for label, rot in (("with the v1-rotation terms", True), ("seed's f", False)):
        logs = [run(HarnessConfig(**MATCHED, rotating_frame=rot), 5.0, seed=1000 + i,
                    robot=circle(1.0, 5.0)) for i in range(M)]
        nees = np.array([lg.nees for lg in logs])
        anees = nees.mean(axis=0)
        t = logs[0].t_s
        print(f"  {label:28s} time-averaged ANEES {anees[t >= 0.5].mean():8.2f}")
        axes[0].semilogy(t, anees, label=label)
        if rot:
            for sensor, d in (("altimeter", 1), ("pixels", 2), ("heading", 1)):
                v = np.concatenate([lg.nis[sensor] for lg in logs])
                b = chi2.ppf([0.005, 0.995], d * v.size) / v.size
                print(f"    NIS {sensor:9s} mean {v.mean():.3f} (d = {d}, K = {v.size}, "
                      f"99 % bounds [{b[0]:.3f}, {b[1]:.3f}])")
                axes[1].hist(v / d, bins=60, range=(0, 6), histtype="step", density=True,
                             label=f"{sensor} NIS / {d}")
    axes[0].axhline(lo, color="k", ls=":")
    axes[0].axhline(hi, color="k", ls=":", label="99 % χ² bounds")
    axes[0].set_xlabel("t (s)")
    axes[0].set_title(f"ANEES over {M} seeded runs (9 states)")
    axes[0].legend()
    x = np.linspace(0.01, 6, 300)
    axes[1].plot(x, chi2.pdf(x, 1), "k:", label="χ²₁")
    axes[1].plot(x, 2 * chi2.pdf(2 * x, 2), "k--", label="χ²₂ / 2")
    axes[1].set_title("NIS per sensor (with rotation terms)")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(out / "seed002_consistency.png", dpi=110)
    plt.close(fig)


def rotorpy(out: Path) -> None:
    from tools.rotorpy_peer import compare, ensure_rotorpy, excitation, fly_ours, fly_rotorpy
    py, why = ensure_rotorpy()
    if py is None:
        print(f"RotorPy comparison skipped: {why}")
        return
    prm = dataclasses.replace(hummingbird(), gravity_m_s2=9.81)
    dt_us = 5000
    cmds = excitation(prm, 2.0, dt_us * 1e-6, seed=7)
    start = ((0.0, 0.0, -5.0), (0.02, -0.01, 0.3))
    a = fly_ours(prm, *start, cmds, dt_us)
    b = fly_rotorpy(py, prm, *start, cmds, dt_us)
    d = compare(a, b)
    print("RotorPy, 2 s open loop, max differences:", {k: f"{v:.3g}" for k, v in d.items()})
    print("  where the difference comes from (max position m, attitude deg):")
    for tau in (0.005, 0.0005):  # RotorPy divides by τ_m: it cannot be 0
        p = dataclasses.replace(prm, motor_time_constant_s=tau)
        peer = fly_rotorpy(py, p, *start, cmds, dt_us)
        for pdt in (1000, 250):
            dd = compare(fly_ours(p, *start, cmds, dt_us, physics_dt_us=pdt), peer)
            print(f"    τ_m {tau * 1e3:3.1f} ms, our step {pdt:4d} µs: "
                  f"{dd['position_m']:.2e} m, {dd['attitude_deg']:.2e}°")
    for amp in (0.0, 0.0025, 0.01):
        c = excitation(prm, 2.0, dt_us * 1e-6, seed=7, amplitude=amp)
        dd = compare(fly_ours(prm, *start, c, dt_us), fly_rotorpy(py, prm, *start, c, dt_us))
        print(f"    excitation ±{amp * 100:.2f} %: {dd['position_m']:.2e} m, "
              f"{dd['attitude_deg']:.2e}°")
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for i, lab in enumerate(("north", "east", "down")):
        axes[0, 0].plot(a.t_s, a.position_ned[:, i], label=f"{lab}, ours")
        axes[0, 0].plot(b.t_s, b.position_ned[:, i], "k:", lw=1)
    axes[0, 0].set_title("position (m); RotorPy dotted")
    axes[0, 0].legend(fontsize=8)
    for i, lab in enumerate(("φ", "θ", "ψ")):
        axes[0, 1].plot(a.t_s, np.degrees(a.euler[:, i]), label=f"{lab}, ours")
        axes[0, 1].plot(b.t_s, np.degrees(b.euler[:, i]), "k:", lw=1)
    axes[0, 1].set_title("attitude (deg); RotorPy dotted")
    axes[0, 1].legend(fontsize=8)
    axes[1, 0].plot(a.t_s, 1000 * np.linalg.norm(a.position_ned - b.position_ned, axis=1))
    axes[1, 0].set_title(f"|Δ position| (mm), max {d['position_m'] * 1000:.2f} mm")
    de = np.degrees(np.abs(np.arctan2(np.sin(a.euler - b.euler), np.cos(a.euler - b.euler))))
    axes[1, 1].plot(a.t_s, de.max(axis=1))
    axes[1, 1].set_title(f"max |Δ Euler angle| (deg), max {d['attitude_deg']:.4f}°")
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "seed002_rotorpy.png", dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    ap.add_argument("--no-rotorpy", action="store_true")
    ap.add_argument("--only-rotorpy", action="store_true")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.only_rotorpy:
        steps(args.out)
        tracking(args.out)
        consistency(args.out)
    if not args.no_rotorpy:
        rotorpy(args.out)


if __name__ == "__main__":
    main()
