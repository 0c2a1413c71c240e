"""Why a realtime release was late: the per-release timelines of a session, classified.

    .venv/bin/python benchmarks/timing_timeline.py DIR [DIR ...] [--threshold-us 50]
        [--plot docs/figures/timing_timeline.png] [--labels before,after]

Reads each session directory's `timing_samples.npz` — `releases_us/<task>` (planned, start,
end of every release, session µs) and, where the process recorded them, `gc_passes_us`
(start, end, generation of each cyclic-GC pass), `events_us` (the wires' deliveries) and
`long_waits_us` (coarse waits whose input handling came back late) — and, for every release
of the timed tasks (IMU, attitude loop, camera, telemetry, lateral loop) that started more
than the threshold after its deadline, looks at what occupied *its own process's* thread
between the deadline and the start (the vehicle process; in the per-computer topology the
plant's, MCU1's or MCU2's, whose events are stored as `<name>@<role>` beside `tasks@<role>`):
    held by <task>   another recorded release ran there (e.g. MCU2's lateral loop) for at
                     least half the lateness
    held by deliveries / input_handling
                     a wire's delivery (for the lateral loop: the decoding of the very fix
                     that triggers it) / the handling of input after a coarse wait
    gc               a garbage-collector pass did
    unrecorded       nothing recorded did: the OS ran something else (another process, an
                     interrupt, the hypervisor), the wake-up from the coarse wait was late,
                     or an unrecorded event ran
Prints the count per cause and task; `--plot` draws each session's release error against
time and the thread's timeline around its worst attitude-loop release.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

TIMED = ("imu", "attitude_loop", "camera", "telemetry", "lateral_loop")
EVENTS = {"events_us": "deliveries", "long_waits_us": "input_handling"}
NO_GC = np.zeros((0, 3), np.int64)


def load_processes(d: Path) -> dict[str, tuple[dict[str, np.ndarray], np.ndarray]]:
    """Process → (task → releases [n, 3] planned/start/end, with its deliveries and late
    input handling as pseudo-tasks; its GC passes [m, 3]) of one session: one process
    ("vehicle") in the vehicle-process topology, plant / mcu1 / mcu2 in the per-computer
    one."""
    z = np.load(d / "timing_samples.npz")
    releases = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith("releases_us/")}
    roles = [k.split("@", 1)[1] for k in z.files if k.startswith("tasks@")]
    if not roles:
        rel = dict(releases)
        for key, name in EVENTS.items():
            if key in z.files:
                rel[name] = z[key]
        return {"vehicle": (rel, z["gc_passes_us"] if "gc_passes_us" in z.files else NO_GC)}
    out = {}
    for role in roles:
        rel = {t: releases[t] for t in z[f"tasks@{role}"] if t in releases}
        for key, name in EVENTS.items():
            if f"{key}@{role}" in z.files:
                rel[name] = z[f"{key}@{role}"]
        gc_key = f"gc_passes_us@{role}"
        out[role] = (rel, z[gc_key] if gc_key in z.files else NO_GC)
    return out


def load(d: Path) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(task → releases, GC passes) of the process that runs the attitude loop."""
    for rel, gcp in load_processes(d).values():
        if "attitude_loop" in rel:
            return rel, gcp
    raise ValueError(f"{d}: no attitude_loop releases in timing_samples.npz")


def _overlap(a0: np.ndarray, a1: np.ndarray, b0: int, b1: int) -> np.ndarray:
    return np.clip(np.minimum(a1, b1) - np.maximum(a0, b0), 0, None)


def classify(rel: dict[str, np.ndarray], gcp: np.ndarray, task: str,
             threshold_us: int) -> list[tuple[int, int, str]]:
    """(planned, lateness µs, cause) of each late release of `task`."""
    out = []
    for planned, start, _ in rel[task]:
        late = int(start - planned)
        if late <= threshold_us:
            continue
        best, cause = 0, "unrecorded"
        for other, r in rel.items():
            if other == task or not len(r):
                continue
            ov = int(_overlap(r[:, 1], r[:, 2], planned, start).sum())
            if ov > best:
                best, cause = ov, f"held by {other}"
        if len(gcp):
            ov = int(_overlap(gcp[:, 0], gcp[:, 1], planned, start).sum())
            if ov > best:
                best, cause = ov, "gc"
        if best < late / 2:
            cause = "unrecorded"
        out.append((int(planned), late, cause))
    return out


def report(d: Path, threshold_us: int) -> dict[str, Counter]:
    procs = load_processes(d)
    n_gc = sum(len(g) for _, g in procs.values())
    print(f"\n{d}: releases later than {threshold_us} µs, by cause "
          f"({n_gc} GC passes recorded)")
    causes: dict[str, Counter] = {}
    for role, (rel, gcp) in procs.items():
        for task in TIMED:
            if task not in rel:
                continue
            c = Counter(cause for _, _, cause in classify(rel, gcp, task, threshold_us))
            causes[task] = c
            total = len(rel[task])
            parts = ", ".join(f"{k} {v}" for k, v in c.most_common()) or "none"
            where = f" ({role})" if len(procs) > 1 else ""
            print(f"  {task + where:22} {sum(c.values()):4} of {total:5}: {parts}")
    return causes


def plot(dirs: list[Path], labels: list[str], path: Path, threshold_us: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = ("physics", "imu", "attitude_loop", "camera", "lateral_loop", "telemetry",
             "deliveries", "input_handling")
    color = {n: f"C{i}" for i, n in enumerate(order)}
    fig, axes = plt.subplots(2, len(dirs), figsize=(6.5 * len(dirs), 7.5), squeeze=False)
    for col, (d, label) in enumerate(zip(dirs, labels, strict=True)):
        rel, gcp = load(d)
        ax = axes[0][col]
        for task in ("imu", "attitude_loop", "lateral_loop"):
            if task in rel:
                r = rel[task]
                ax.plot(r[:, 0] / 1e6, np.maximum(r[:, 1] - r[:, 0], 1), ".", ms=2,
                        label=task, color=color[task])
        ax.axhline(threshold_us, color="k", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_xlabel("session time (s)")
        ax.set_ylabel("release error (µs)")
        ax.set_title(f"{label}: release error of every release")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[1][col]
        att = rel["attitude_loop"]
        worst = int(np.argmax(att[:, 1] - att[:, 0]))
        p0 = int(att[worst, 0])
        w0, w1 = p0 - 3000, p0 + 3000
        names = [n for n in order if n in rel and len(rel[n])]
        for y, task in enumerate(names):
            r = rel[task]
            m = (r[:, 2] >= w0) & (r[:, 1] <= w1)
            for planned, start, end in r[m]:
                ax.barh(y, max(end - start, 15), left=start - p0, height=0.6,
                        color=color[task])
                if task not in ("physics", "deliveries", "input_handling"):
                    ax.plot([(planned - p0)], [y], "k|", ms=12)
        if len(gcp):
            m = (gcp[:, 1] >= w0) & (gcp[:, 0] <= w1)
            for s, e, _ in gcp[m]:
                ax.barh(len(names), max(e - s, 15), left=s - p0, height=0.6, color="k")
        ax.set_yticks(range(len(names) + 1), [*names, "gc"])
        ax.set_xlim(-3000, 3000)
        ax.set_xlabel("µs from the worst attitude-loop release's deadline (| = a deadline)")
        late = int(att[worst, 1] - att[worst, 0])
        ax.set_title(f"{label}: the thread around it ({late} µs late)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"\nwrote {path}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--threshold-us", type=int, default=50)
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--labels", help="comma-separated, one per DIR (default: the names)")
    args = ap.parse_args()
    for d in args.dirs:
        if not (d / "timing_samples.npz").is_file():
            print(f"timing_timeline: {d}: no timing_samples.npz", file=sys.stderr)
            return 2
    labels = args.labels.split(",") if args.labels else [d.name for d in args.dirs]
    if len(labels) != len(args.dirs):
        print("timing_timeline: --labels needs one label per DIR", file=sys.stderr)
        return 2
    for d in args.dirs:
        report(d, args.threshold_us)
    if args.plot:
        plot(args.dirs, labels, args.plot, args.threshold_us)
    return 0


if __name__ == "__main__":
    sys.exit(main())
