"""Seed 003's chapter-4 study: the planar estimators against the 8-point algorithm.

Setting (§4, words only in the seed — its figures are lost): 50 random points uniformly within a
60° field of view; for the 8-point algorithm their depths are uniform in [z_min, z_max] focal
lengths (100–400 unless varied), for the planar algorithms they lie on the fronto-parallel plane
at (z_min + z_max)/2; Gaussian noise on the correspondences and on the image velocities; every
plotted value is the mean of 50 trials. Three sweeps — noise, depth, motion axis — and the cost
against the number of points.

What the seed leaves open and this module fixes (docs/seed003_landing.md):

* Units: lengths in focal lengths, as in the seed; a pixel is 1/f_px of a focal length with
  f_px = 320/tan 30° = 554.3 (a 640-px-wide image across 60°). Noise σ is in pixels on both
  images' points and, for the differential case, σ px per unit time on ẋ as well as σ px on x.
* Motion: translation T = 20 focal lengths (or 20 per unit time) and rotation 5° (or 5° per unit
  time); in the noise and depth sweeps along t = (1, 1, 1)/√3 and about (1, −1, 1)/√3, in the
  axis sweep along / about each camera axis.
* Depth sweep: z_min = 100 and z_max from 101 to 400, so the 8-point algorithm's depth
  variation goes from almost none to 300 while the plane moves from 100.5 to 250.
* Baselines: discrete — OpenCV's `findFundamentalMat(FM_8POINT)` on calibrated points (F = E),
  then `recoverPose`; differential — the continuous 8-point algorithm of the seed's ref. [14]
  (`groundstation.vision.differential_epipolar`; OpenCV has none).
* Disambiguation of the planar solutions: the §6.1 rule, ‖n − Rᵀn_F‖ smallest, with n_F the
  plane normal in frame 0 (discrete) and the known normal in the current frame (differential).

Errors: rotation — the angle of R_estᵀR (deg); translation — the angle between the estimated and
true directions of p/d, t or v (deg), the only translation error the 8-point algorithm has; ω —
‖ω_est − ω‖/‖ω‖ (%); planar only: the normal's angle (deg) and the relative error of ‖p/d‖,
‖v/d‖ (%).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from groundstation.vision.differential_epipolar import continuous_eight_point
from groundstation.vision.differential_planar import (
    decompose_planar_differential,
    estimate_planar_differential,
)
from groundstation.vision.landing_disambiguation import (
    pick_by_known_normal,
    pick_velocity_by_known_normal,
)
from groundstation.vision.planar_homography import (
    decompose_planar_essential,
    estimate_planar_essential,
)
from groundstation.vision.so3 import exp_so3, hat, rotation_angle

AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]),
        "z": np.array([0.0, 0.0, 1.0])}
GENERIC_T = np.array([1.0, 1.0, 1.0]) / math.sqrt(3.0)
GENERIC_W = np.array([1.0, -1.0, 1.0]) / math.sqrt(3.0)

#: Columns of every result row, with their units.
METRICS = {
    "planar_R_deg": "discrete planar: rotation error (deg)",
    "planar_T_deg": "discrete planar: translation direction error (deg)",
    "planar_n_deg": "discrete planar: normal error (deg)",
    "planar_T_mag_pct": "discrete planar: ‖p/d‖ error (%)",
    "eight_R_deg": "discrete 8-point: rotation error (deg)",
    "eight_T_deg": "discrete 8-point: translation direction error (deg)",
    "dplanar_w_pct": "differential planar: ω error (%)",
    "dplanar_V_deg": "differential planar: v/d direction error (deg)",
    "dplanar_n_deg": "differential planar: normal error (deg)",
    "dplanar_V_mag_pct": "differential planar: ‖v/d‖ error (%)",
    "deight_w_pct": "differential 8-point: ω error (%)",
    "deight_V_deg": "differential 8-point: v direction error (deg)",
}


@dataclass(frozen=True)
class BenchConfig:
    """The chapter-4 setting; every number the seed gives, plus the ones it leaves open."""

    n_points: int = 50
    fov_deg: float = 60.0
    z_min: float = 100.0
    z_max: float = 400.0
    trials: int = 50
    f_px: float = 320.0 / math.tan(math.radians(30.0))
    translation: float = 20.0
    rotation_deg: float = 5.0
    seed: int = 0
    noise_levels_px: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 3.0, 4.0)
    depth_z_max: tuple[float, ...] = (101.0, 125.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0)
    depth_noise_px: float = 1.0
    generic_noise_px: float = 1.0
    axis_noise_px: tuple[float, float] = (0.5, 2.0)
    cost_points: tuple[int, ...] = (8, 16, 32, 64, 128, 256, 512, 1024)
    cost_repeats: int = 200


@dataclass
class BenchResult:
    config: BenchConfig
    noise: list[dict] = field(default_factory=list)
    depth: list[dict] = field(default_factory=list)
    axes: list[dict] = field(default_factory=list)
    cost: list[dict] = field(default_factory=list)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _fov_points(rng: np.random.Generator, cfg: BenchConfig) -> np.ndarray:
    """(m, 3) homogeneous image points uniform in the square field of view."""
    h = math.tan(math.radians(cfg.fov_deg / 2))
    return np.column_stack([rng.uniform(-h, h, (cfg.n_points, 2)), np.ones(cfg.n_points)])


def _noisy(rng: np.random.Generator, x: np.ndarray, sigma: float) -> np.ndarray:
    return x[:, :2] + rng.normal(0.0, sigma, (len(x), 2))


def eight_point_opencv(x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t/‖t‖) with q⁰ = R q¹ + t by OpenCV's linear 8-point algorithm + recoverPose."""
    p1 = np.ascontiguousarray(x1[:, :2], dtype=np.float64)
    p0 = np.ascontiguousarray(x0[:, :2], dtype=np.float64)
    E, _ = cv2.findFundamentalMat(p1, p0, cv2.FM_8POINT)  # x⁰ᵀ E x¹ = 0
    if E is None or E.shape != (3, 3):
        return np.full((3, 3), np.nan), np.full(3, np.nan)
    _, R, t, _, _ = cv2.recoverPose(E, p1, p0, cameraMatrix=np.eye(3), distanceThresh=1e9)
    return R, t.ravel()


def one_trial(rng: np.random.Generator, cfg: BenchConfig, t_dir: np.ndarray, w_dir: np.ndarray,
              sigma_px: float, z_max: float | None = None) -> dict:
    """One draw of points and noise; the errors of the four estimators (keys of METRICS)."""
    z_max = cfg.z_max if z_max is None else z_max
    sigma = sigma_px / cfg.f_px
    R = exp_so3(math.radians(cfg.rotation_deg) * w_dir)
    p = cfg.translation * t_dir
    omega, v = math.radians(cfg.rotation_deg) * w_dir, cfg.translation * t_dir
    D = 0.5 * (cfg.z_min + z_max)
    n = np.array([0.0, 0.0, 1.0])
    out: dict[str, float] = {}

    # discrete planar: points on the fronto-parallel plane z = D of frame 1
    X1 = _fov_points(rng, cfg)
    q1 = X1 * D
    q0 = q1 @ R.T + p
    X0 = q0 / q0[:, 2:3]
    x0n, x1n = _noisy(rng, X0, sigma), _noisy(rng, X1, sigma)
    A = estimate_planar_essential(x0n, x1n)
    sol, _ = pick_by_known_normal(decompose_planar_essential(A, x1n), R @ n)
    out["planar_R_deg"] = math.degrees(rotation_angle(sol.R.T @ R))
    out["planar_T_deg"] = _angle_deg(sol.p_over_d, p)
    out["planar_n_deg"] = _angle_deg(sol.n, n) if np.all(np.isfinite(sol.n)) else math.nan
    out["planar_T_mag_pct"] = 100 * abs(np.linalg.norm(sol.p_over_d) / np.linalg.norm(p / D) - 1)

    # discrete 8-point: the same rays, depths uniform in [z_min, z_max]
    X1 = _fov_points(rng, cfg)
    q1 = X1 * rng.uniform(cfg.z_min, z_max, (cfg.n_points, 1))
    q0 = q1 @ R.T + p
    X0 = q0 / q0[:, 2:3]
    Re, te = eight_point_opencv(_noisy(rng, X0, sigma), _noisy(rng, X1, sigma))
    out["eight_R_deg"] = math.degrees(rotation_angle(Re.T @ R)) if np.all(np.isfinite(Re)) \
        else math.nan
    out["eight_T_deg"] = _angle_deg(te, p) if np.all(np.isfinite(te)) else math.nan

    # differential: q̇ = −ω̂q − v (eq. 2.4), ẋ = (q̇ − x q̇_z)/q_z
    def flow(X: np.ndarray, q: np.ndarray) -> np.ndarray:
        qd = -q @ hat(omega).T - v
        return (qd[:, :2] - X[:, :2] * qd[:, 2:3]) / q[:, 2:3]

    X = _fov_points(rng, cfg)
    q = X * D
    xd = flow(X, q)
    xn, xdn = _noisy(rng, X, sigma), xd + rng.normal(0.0, sigma, xd.shape)
    B = estimate_planar_differential(xn, xdn)
    vel, _ = pick_velocity_by_known_normal(decompose_planar_differential(B, xn), np.eye(3), n)
    out["dplanar_w_pct"] = 100 * np.linalg.norm(vel.omega - omega) / np.linalg.norm(omega)
    out["dplanar_V_deg"] = _angle_deg(vel.v_over_d, v)
    out["dplanar_n_deg"] = _angle_deg(vel.n, n) if np.all(np.isfinite(vel.n)) else math.nan
    out["dplanar_V_mag_pct"] = 100 * abs(np.linalg.norm(vel.v_over_d) / np.linalg.norm(v / D) - 1)

    X = _fov_points(rng, cfg)
    q = X * rng.uniform(cfg.z_min, z_max, (cfg.n_points, 1))
    xd = flow(X, q)
    est = continuous_eight_point(_noisy(rng, X, sigma), xd + rng.normal(0.0, sigma, xd.shape))
    out["deight_w_pct"] = 100 * np.linalg.norm(est.omega - omega) / np.linalg.norm(omega)
    out["deight_V_deg"] = _angle_deg(est.v_dir, v)
    return out


def mean_of_trials(rng: np.random.Generator, cfg: BenchConfig, t_dir: np.ndarray,
                   w_dir: np.ndarray, sigma_px: float, z_max: float | None = None) -> dict:
    """Mean of `cfg.trials` trials of every metric (NaN trials — failed estimates — skipped)."""
    rows = [one_trial(rng, cfg, t_dir, w_dir, sigma_px, z_max) for _ in range(cfg.trials)]
    return {k: float(np.nanmean([r[k] for r in rows])) for k in METRICS}


def _time_us(fn, repeats: int, *args) -> float:
    """Median wall time of fn(*args) in µs over `repeats` calls (after one warm-up call)."""
    fn(*args)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def planar_discrete(x0: np.ndarray, x1: np.ndarray):
    """One discrete planar estimate: A (§3.1) and its physical decompositions."""
    return decompose_planar_essential(estimate_planar_essential(x0, x1), x1)


def planar_differential(x: np.ndarray, x_dot: np.ndarray):
    """One differential planar estimate: B (§3.2.1) and its physical decompositions."""
    return decompose_planar_differential(estimate_planar_differential(x, x_dot), x)


def _both_planar(x0: np.ndarray, x1: np.ndarray, x_dot: np.ndarray):
    return planar_discrete(x0, x1), planar_differential(x1, x_dot)


def cost_sweep(cfg: BenchConfig, rng: np.random.Generator, rounds: int = 5) -> list[dict]:
    """Median time of one estimate against the number of points m (§3.3: O(m)).

    `rounds` interleaved passes over all m (each the median of cost_repeats/rounds calls), the
    median of the passes reported: load from other jobs then affects every m alike.
    """
    R = exp_so3(math.radians(cfg.rotation_deg) * GENERIC_W)
    p = cfg.translation * GENERIC_T
    omega, v = math.radians(cfg.rotation_deg) * GENERIC_W, cfg.translation * GENERIC_T
    n = max(1, cfg.cost_repeats // rounds)
    cases = []
    for m in cfg.cost_points:
        c = replace(cfg, n_points=m)
        X1 = _fov_points(rng, c)
        q1 = X1 * 250.0
        q0 = q1 @ R.T + p
        x0, x1 = (q0 / q0[:, 2:3])[:, :2], X1[:, :2]
        qd = -q1 @ hat(omega).T - v
        xd = (qd[:, :2] - X1[:, :2] * qd[:, 2:3]) / q1[:, 2:3]
        q8 = X1 * rng.uniform(100.0, 400.0, (m, 1))
        q80 = q8 @ R.T + p
        x80 = (q80 / q80[:, 2:3])[:, :2]
        qd8 = -q8 @ hat(omega).T - v
        xd8 = (qd8[:, :2] - X1[:, :2] * qd8[:, 2:3]) / q8[:, 2:3]
        cases.append((m, {
            "planar_us": (planar_discrete, (x0, x1)),
            "dplanar_us": (planar_differential, (x1, xd)),
            "both_planar_us": (_both_planar, (x0, x1, xd)),
            "eight_us": (eight_point_opencv, (x80, x1)),
            "deight_us": (continuous_eight_point, (x1, xd8)),
        }))
    samples: dict[tuple[int, str], list[float]] = {}
    for _ in range(rounds):
        for m, fns in cases:
            for key, (fn, args) in fns.items():
                samples.setdefault((m, key), []).append(_time_us(fn, n, *args))
    return [{"m": m, **{key: float(np.median(samples[(m, key)])) for key in fns}}
            for m, fns in cases]


def linear_fit(ms: list[int], us: list[float]) -> tuple[float, float, float]:
    """Least-squares time = a + b·m: (a µs, b µs per point, R²)."""
    M = np.column_stack([np.ones(len(ms)), np.asarray(ms, dtype=float)])
    y = np.asarray(us, dtype=float)
    coef, *_ = np.linalg.lstsq(M, y, rcond=None)
    res = y - M @ coef
    r2 = 1.0 - float(res @ res) / float(((y - y.mean()) ** 2).sum())
    return float(coef[0]), float(coef[1]), r2


def run_bench(cfg: BenchConfig | None = None, with_cost: bool = True) -> BenchResult:
    """All three sweeps (and the cost sweep), deterministic for a given `cfg.seed`."""
    cfg = cfg or BenchConfig()
    ss = np.random.SeedSequence(cfg.seed)
    r_noise, r_depth, r_axes, r_cost = (np.random.default_rng(s) for s in ss.spawn(4))
    res = BenchResult(config=cfg)
    for s in cfg.noise_levels_px:
        res.noise.append({"sigma_px": s, **mean_of_trials(r_noise, cfg, GENERIC_T, GENERIC_W, s)})
    for zm in cfg.depth_z_max:
        row = mean_of_trials(r_depth, cfg, GENERIC_T, GENERIC_W, cfg.depth_noise_px, zm)
        res.depth.append({"z_max": zm, "plane_depth": 0.5 * (cfg.z_min + zm), **row})
    for s in cfg.axis_noise_px:
        for tn, t in AXES.items():
            for wn, w in AXES.items():
                row = mean_of_trials(r_axes, cfg, t, w, s)
                res.axes.append({"sigma_px": s, "T": tn, "W": wn, **row})
    if with_cost:
        res.cost = cost_sweep(cfg, r_cost)
    return res


# --- comparison, table, plots -------------------------------------------------------------

PAIRS = [  # (planar metric, 8-point metric, label)
    ("planar_R_deg", "eight_R_deg", "discrete R"),
    ("planar_T_deg", "eight_T_deg", "discrete translation direction"),
    ("dplanar_w_pct", "deight_w_pct", "differential ω"),
    ("dplanar_V_deg", "deight_V_deg", "differential v direction"),
]


def axis_verdict(res: BenchResult) -> list[dict]:
    """Per axis pair and noise level: which metrics the planar algorithm wins (lower error)."""
    out = []
    for row in res.axes:
        wins = {lab: row[a] < row[b] for a, b, lab in PAIRS}
        out.append({"sigma_px": row["sigma_px"], "T": row["T"], "W": row["W"], **wins})
    return out


def verdict_text(res: BenchResult) -> str:
    """Where planar beats 8-point and where not, in words, from the axis and noise sweeps."""
    lines = []
    for a, b, lab in PAIRS:
        lost = [f"T{r['T']}/W{r['W']}@{r['sigma_px']:g}px" for r in res.axes if r[a] >= r[b]]
        n = len(res.axes)
        lines.append(f"{lab}: planar better in {n - len(lost)}/{n} axis cases"
                     + (f"; not in {', '.join(lost)}" if lost else ""))
        lostn = [f"{r['sigma_px']:g}" for r in res.noise if r[a] >= r[b]]
        lines.append(f"  noise sweep: planar better at {len(res.noise) - len(lostn)}/"
                     f"{len(res.noise)} noise levels" + (f" (not at {', '.join(lostn)} px)"
                                                         if lostn else ""))
    return "\n".join(lines)


def _fmt(v: float) -> str:
    return f"{v:.3g}" if math.isfinite(v) else "nan"


def markdown_tables(res: BenchResult) -> str:
    """The bench's figures as Markdown tables (noise, depth, axes, cost)."""
    keys = ["planar_R_deg", "eight_R_deg", "planar_T_deg", "eight_T_deg", "planar_n_deg",
            "dplanar_w_pct", "deight_w_pct", "dplanar_V_deg", "deight_V_deg", "dplanar_n_deg"]
    head = ("| R° planar | R° 8-pt | T° planar | T° 8-pt | n° planar | ω% planar | ω% 8-pt "
            "| V° planar | V° 8-pt | n° diff. |")
    sep = "|---" * (len(keys) + 1) + "|"
    out = ["Noise sweep (depths 100–400, plane at 250; mean of "
           f"{res.config.trials} trials):", "", "| σ px " + head, sep]
    out += [f"| {r['sigma_px']:g} | " + " | ".join(_fmt(r[k]) for k in keys) + " |"
            for r in res.noise]
    out += ["", f"Depth sweep (z_min = 100, σ = {res.config.depth_noise_px:g} px):", "",
            "| z_max (plane) " + head, sep]
    out += [f"| {r['z_max']:g} ({r['plane_depth']:g}) | " + " | ".join(_fmt(r[k]) for k in keys)
            + " |" for r in res.depth]
    out += ["", "Motion-axis sweep (translation along T, rotation about W):", "",
            "| σ px | T | W " + head, "|---|---" + sep]
    out += [f"| {r['sigma_px']:g} | {r['T']} | {r['W']} | " + " | ".join(_fmt(r[k]) for k in keys)
            + " |" for r in res.axes]
    if res.cost:
        out += ["", "Cost per estimate (median µs):", "",
                "| m | discrete planar | differential planar | both planar | OpenCV 8-pt "
                "| continuous 8-pt |", "|---|---|---|---|---|---|"]
        out += [f"| {r['m']} | {r['planar_us']:.0f} | {r['dplanar_us']:.0f} | "
                f"{r['both_planar_us']:.0f} | {r['eight_us']:.0f} | {r['deight_us']:.0f} |"
                for r in res.cost]
    return "\n".join(out)


def write_plots(res: BenchResult, out_dir) -> list[str]:
    """PNG figures of the four sweeps into out_dir; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    panels = [("planar_R_deg", "eight_R_deg", "discrete: R error (deg)"),
              ("planar_T_deg", "eight_T_deg", "discrete: translation dir. error (deg)"),
              ("dplanar_w_pct", "deight_w_pct", "differential: ω error (%)"),
              ("dplanar_V_deg", "deight_V_deg", "differential: v dir. error (deg)")]

    def sweep(rows, xkey, xlabel, name, title):
        fig, axs = plt.subplots(1, 4, figsize=(15, 3.6))
        x = [r[xkey] for r in rows]
        for ax, (a, b, lab) in zip(axs, panels, strict=True):
            ax.plot(x, [r[a] for r in rows], "o-", label="planar")
            ax.plot(x, [r[b] for r in rows], "s--", label="8-point")
            ax.set_title(lab, fontsize=9)
            ax.set_xlabel(xlabel)
            ax.set_yscale("log")
            ax.grid(True, alpha=0.3)
        axs[0].legend()
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(str(path))

    sweep(res.noise, "sigma_px", "noise σ (px)", "landing_bench_noise.png",
          "Noise sensitivity (seed 003 Fig. 4.2): depths 100–400 f, plane at 250 f")
    sweep(res.depth, "z_max", "z_max (f); plane at (100 + z_max)/2", "landing_bench_depth.png",
          f"Depth sensitivity (Fig. 4.1): z_min = 100 f, σ = {res.config.depth_noise_px:g} px")

    paths.append(_axes_plot(plt, res, panels, out))
    if res.cost:
        fig, ax = plt.subplots(figsize=(6, 4))
        ms = [r["m"] for r in res.cost]
        for key, lab in (("planar_us", "discrete planar"), ("dplanar_us", "differential planar"),
                         ("eight_us", "OpenCV 8-point"), ("deight_us", "continuous 8-point")):
            ax.plot(ms, [r[key] for r in res.cost], "o-", label=lab)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("points m")
        ax.set_ylabel("median time per estimate (µs)")
        ax.set_title("Cost against the number of points (§3.3: O(m))", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / "landing_bench_cost.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(str(path))
    return paths


def _axes_plot(plt, res: BenchResult, panels: list, out) -> str:  # noqa: ANN001
    """The motion-axis sweep as bars, one row per noise level; returns its path."""
    fig, axs = plt.subplots(len(res.config.axis_noise_px), 4, figsize=(15, 6.5), squeeze=False)
    for i, s in enumerate(res.config.axis_noise_px):
        rows = [r for r in res.axes if r["sigma_px"] == s]
        labels = [f"T{r['T']}W{r['W']}" for r in rows]
        xs = np.arange(len(rows))
        for ax, (a, b, lab) in zip(axs[i], panels, strict=True):
            ax.bar(xs - 0.2, [r[a] for r in rows], 0.4, label="planar")
            ax.bar(xs + 0.2, [r[b] for r in rows], 0.4, label="8-point")
            ax.set_xticks(xs, labels, rotation=90, fontsize=7)
            ax.set_yscale("log")
            ax.set_title(f"{lab}, σ = {s:g} px", fontsize=9)
            ax.grid(True, axis="y", alpha=0.3)
    axs[0][0].legend(fontsize=8)
    fig.suptitle("Motion sensitivity (Figs. 4.3, 4.4): translation along T, rotation about W",
                 fontsize=10)
    fig.tight_layout()
    path = out / "landing_bench_axes.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path)
