"""RotorPy as a peer for the quadrotor plant: the same airframe and motor commands, flown open loop.

RotorPy (github.com/spencerfolk/rotorpy) lives in its own virtual environment, `.venv-rotorpy/`
at the repository root (gitignored), built on first use: `pip install --no-deps rotorpy==3.0.0`
plus numpy and scipy. Its declared dependencies (gymnasium, cvxopt, pandas, matplotlib, …; torch
in 2.1.x, several GB) serve its other parts; `rotorpy.vehicles.multirotor`, the model compared
here, needs only numpy and scipy. The peer runs as a child process (`_rotorpy_fly.py`), fed and
read through JSON, so no RotorPy code enters this project's interpreter.

The mapping (docs/seed002_quadrotor.md):
- frames: RotorPy's world is z up and its body x forward, y left, z up — seed 000's paper frames,
  mapped to NED/FRD by `protocol.frames` (D = diag(1, −1, −1));
- airframe: the same mass, inertia, arm and motor constants; + layout rotors (front, right,
  back, left) at ±ℓ on the body axes, rotor_directions (+1, −1, +1, −1) (front/back clockwise);
- motors: our δ_i ∈ [0, 1] gives F_i = k1 δ_i; RotorPy's rotor speed ω_i gives k_η ω_i², so
  ω_i = ω_max √δ_i with k1 = k_η ω_max², and k_m = k2 / ω_max²;
- aerodynamics off (`aero=False`, seed 002 neglects them), no ground, no motor noise; RotorPy's
  solve_ivp at rtol 1e-10, atol 1e-12 so that its integration error is not the difference seen.
The one model difference: RotorPy lags the rotor *speed* (ω̇ = (ω_c − ω)/τ_m), seed 002's motor
lags the command and so the thrust (δ̇ = (δ_c − δ)/τ_m). They agree to first order about hover
(dF/F = 2 dω/ω); the second-order remainder is what the comparison bounds.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams
from protocol.frames import (
    R_to_euler_zyx,
    euler_zyx_to_quat,
    euler_zyx_to_R,
    ned_to_paper,
    quat_to_R,
    zup_rotation_to_ned,
)

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv-rotorpy"
READY = VENV / ".installed"
ROTORPY_VERSION = "3.0.0"
FLY_SCRIPT = Path(__file__).resolve().parent / "_rotorpy_fly.py"
OMEGA_MAX = 1500.0  # rad/s; any value works, the map ω = ω_max √δ absorbs it


def _venv_python() -> Path:
    return VENV / ("Scripts" if os.name == "nt" else "bin") / ("python.exe" if os.name == "nt"
                                                               else "python")


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("ERROR")]
    return (errors or lines or ["(no output)"])[-1]


def ensure_rotorpy(timeout_s: float = 600.0) -> tuple[Path | None, str]:
    """The RotorPy venv's python, building the venv if needed; (None, reason) if it cannot."""
    py = _venv_python()
    if READY.exists() and py.exists():
        r = subprocess.run([str(py), "-c", "import rotorpy.vehicles.multirotor"],
                           capture_output=True, timeout=120)
        if r.returncode == 0:
            return py, ""
    shutil.rmtree(VENV, ignore_errors=True)
    r = subprocess.run([sys.executable, "-m", "venv", str(VENV)], capture_output=True, text=True,
                       timeout=120)
    if r.returncode != 0:
        return None, f"cannot create a venv for RotorPy: {_last_line(r.stderr + r.stdout)}"
    env = dict(os.environ, PIP_NO_INPUT="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    env.pop("PYTHONPATH", None)
    for args in (["--no-deps", f"rotorpy=={ROTORPY_VERSION}"], ["numpy", "scipy"]):
        try:
            r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", *args],
                               capture_output=True, text=True, timeout=timeout_s, env=env)
        except subprocess.TimeoutExpired:
            return None, f"pip install {' '.join(args)} exceeded {timeout_s:.0f} s"
        if r.returncode != 0:
            return None, f"pip install {' '.join(args)} failed: {_last_line(r.stderr + r.stdout)}"
    r = subprocess.run([str(py), "-c", "import rotorpy.vehicles.multirotor"],
                       capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        return None, f"RotorPy installed but does not import: {_last_line(r.stderr)}"
    READY.write_text(ROTORPY_VERSION + "\n")
    return py, ""


@dataclass(frozen=True)
class Trajectory:
    """States at every command step, NED / FRD: t, position, NED velocity, (φ, θ, ψ), rates."""

    t_s: np.ndarray
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    euler: np.ndarray
    rates_frd: np.ndarray


def excitation(params: QuadrotorParams, duration_s: float, dt_s: float, seed: int,
               amplitude: float = 0.005, hold_s: float = 0.05) -> np.ndarray:
    """Hover commands plus a seeded excitation: each δ_i = δ_h (1 + a n), n ~ N(0, 1) held
    for `hold_s`; rows are the commands of each step, columns (f, r, b, l)."""
    rng = np.random.default_rng(seed)
    n_steps = int(round(duration_s / dt_s))
    per_hold = max(1, int(round(hold_s / dt_s)))
    draws = rng.normal(0.0, 1.0, (n_steps // per_hold + 1, 4))
    return params.hover_delta * (1.0 + amplitude * np.repeat(draws, per_hold, axis=0)[:n_steps])


def fly_ours(params: QuadrotorParams, position_ned: tuple[float, float, float],
             euler: tuple[float, float, float], commands: np.ndarray, dt_us: int,
             physics_dt_us: int = 1000) -> Trajectory:
    """Our plant from a hover start, one command row per `dt_us` (physics at its own step)."""
    if dt_us % physics_dt_us:
        raise ValueError("the command period must be a multiple of the physics step")
    plant = Quadrotor(params, physics_dt_us)
    plant.reset(0, position_ned, euler)
    rows = []
    for k in range(len(commands) + 1):
        tr = plant.truth()
        rows.append((k * dt_us * 1e-6, *tr.position_ned_m, *tr.velocity_ned_m_s, *tr.euler_rad,
                     *tr.body_rates_rad_s))
        if k < len(commands):
            plant.set_motor_commands(tuple(commands[k]))
            for _ in range(dt_us // physics_dt_us):
                plant.step()
    a = np.array(rows)
    return Trajectory(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10], a[:, 10:13])


def rotorpy_params(params: QuadrotorParams) -> dict:
    """Our airframe in RotorPy's `quad_params` format (+ layout, lists for JSON)."""
    Jx, Jy, Jz = params.inertia_kg_m2
    ell = params.arm_length_m
    return {
        "mass": params.mass_kg, "Ixx": Jx, "Iyy": Jy, "Izz": Jz, "Ixy": 0.0, "Ixz": 0.0,
        "Iyz": 0.0, "num_rotors": 4,
        "rotor_pos": {"r1": [ell, 0.0, 0.0], "r2": [0.0, -ell, 0.0], "r3": [-ell, 0.0, 0.0],
                      "r4": [0.0, ell, 0.0]},
        "rotor_directions": [1, -1, 1, -1],
        "k_eta": params.k1_n / OMEGA_MAX ** 2, "k_m": params.k2_nm / OMEGA_MAX ** 2,
        "tau_m": params.motor_time_constant_s, "rotor_speed_min": 0.0,
        "rotor_speed_max": OMEGA_MAX, "motor_noise_std": 0.0,
        "gravity": params.gravity_m_s2,
    }


def fly_rotorpy(python: Path, params: QuadrotorParams, position_ned: tuple[float, float, float],
                euler: tuple[float, float, float], commands: np.ndarray,
                dt_us: int) -> Trajectory:
    """The same flight in RotorPy (child process), converted back to NED / FRD."""
    phi, theta, psi = euler
    # Our attitude as a z-up rotation: the same physical rotation, D R D, as RotorPy's [x,y,z,w].
    R_zup = zup_rotation_to_ned(euler_zyx_to_R(psi, theta, phi))
    psi_z, theta_z, phi_z = R_to_euler_zyx(R_zup)
    w, x, y, z = euler_zyx_to_quat(psi_z, theta_z, phi_z)
    hover_speed = OMEGA_MAX * math.sqrt(params.hover_delta)
    job = {"params": rotorpy_params(params), "dt": dt_us * 1e-6,
           "x": list(ned_to_paper(position_ned)), "q": [x, y, z, w],
           "rotor_speeds": [hover_speed] * 4,
           "cmd_motor_speeds": (OMEGA_MAX * np.sqrt(np.clip(commands, 0.0, 1.0))).tolist()}
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp, "job.json"), Path(tmp, "out.json")
        src.write_text(json.dumps(job))
        env = dict(os.environ)
        env.pop("PYTHONPATH", None)
        r = subprocess.run([str(python), str(FLY_SCRIPT), str(src), str(dst)],
                           capture_output=True, text=True, timeout=600, env=env, cwd=tmp)
        if r.returncode != 0:
            raise RuntimeError(f"RotorPy flight failed: {_last_line(r.stderr)}")
        out = json.loads(dst.read_text())
    pos, vel, eul, rates = [], [], [], []
    for xs, vs, qs, ws in zip(out["x"], out["v"], out["q"], out["w"], strict=True):
        pos.append(ned_to_paper(tuple(xs)))
        vel.append(ned_to_paper(tuple(vs)))
        R = zup_rotation_to_ned(quat_to_R((qs[3], qs[0], qs[1], qs[2])))
        ps, th, ph = R_to_euler_zyx(R)
        eul.append((ph, th, ps))
        rates.append(ned_to_paper(tuple(ws)))  # body FLU → FRD: the same diag(1, −1, −1)
    t = np.arange(len(pos)) * dt_us * 1e-6
    return Trajectory(t, np.array(pos), np.array(vel), np.array(eul), np.array(rates))


def compare(a: Trajectory, b: Trajectory) -> dict[str, float]:
    """Largest position (m), velocity (m/s), attitude (deg) and rate (deg/s) differences."""
    de = a.euler - b.euler
    de = np.degrees(np.arctan2(np.sin(de), np.cos(de)))
    return {"position_m": float(np.max(np.linalg.norm(a.position_ned - b.position_ned, axis=1))),
            "velocity_m_s": float(np.max(np.linalg.norm(a.velocity_ned - b.velocity_ned,
                                                        axis=1))),
            "attitude_deg": float(np.max(np.abs(de))),
            "rates_deg_s": float(np.max(np.abs(np.degrees(a.rates_frd - b.rates_frd))))}
