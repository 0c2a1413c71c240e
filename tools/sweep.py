"""`sitl sweep`: in-process sessions over a parameter grid × seeds, on dask.distributed.

    sitl sweep --grid KEY=V1,V2,… [--grid …] --seeds N --duration S --out DIR
               [--scheduler tcp://HOST:PORT] [--workers N] [--set K=V]… [--config FILE]
               [--keep-runs]

Every run is `tools.sweep_run.run_one`: the same `load_config` + `InProcessSession` path as
`sitl run --mode inprocess`, so each row re-runs exactly with the command `sweep.json` lists
for it. Grid keys are `--set` overrides (aliases such as `modem.latency_ms` included): every
grid point's configuration is built before anything starts, so a bad key or value names
itself and exits 2. Seeds are `session.seed` (of the config, default 7) + 0 … N−1.

Runs go to a dask `LocalCluster` (worker processes, one thread each, `--workers` of them,
default one per core) or to an existing cluster with `--scheduler`; its workers must be able
to import this project (`pip install -e .`). A run that raises, diverges or loses its worker is
a crashed row, never the end of the sweep.

DIR gets `runs.csv` (one row per run), `sweep.json` (the grid, seeds and each run's `sitl run`
command), `sweep.png` (`tools/sweep_plot.py`). Per-run session directories (truth.csv ≈ 0.9 MB
per 30 s, modem.tlog, timing.json, …) are written to DIR/runs/<id>/ only with `--keep-runs`:
by default a sweep keeps only its summary, and any row can be flown again to get them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from protocol.cli_format import DefaultsHelpFormatter
from tools.sweep_grid import GridAxis, grid_points, parse_grid
from tools.sweep_run import FIGURES, RunSpec, crashed_row, run_one

#: Kinds whose sessions a sweep row cannot yet describe (refused before any run starts).
NO_SWEEP_FIGURES = {
    "landing": "sitl sweep has no row for a landing yet (its figures are a touchdown, not a "
               "hover); the landing's noise study is benchmarks/bench_landing.py",
}

def base_seed_and_duration(config_path: str | None, overrides: list[str]) -> tuple[int, float]:
    """`session.seed` and `session.duration_s` of the base configuration (validates it)."""
    from tools.config import load_config

    cfg = load_config(config_path, overrides)
    return cfg.session.seed, cfg.session.duration_s


def build_specs(axes: list[GridAxis], seeds: int, duration_s: float | None,
                base_overrides: list[str], config_path: str | None = None,
                runs_dir: Path | None = None) -> list[RunSpec]:
    """One RunSpec per grid point × seed; every point's config is validated (ConfigError)."""
    from protocol.config import ConfigError
    from tools.config import load_config

    if seeds < 1:
        raise ConfigError("--seeds", "must be ≥ 1")
    seed0, dur0 = base_seed_and_duration(config_path, base_overrides)
    duration = float(duration_s if duration_s is not None else dur0)
    specs = []
    for i, point in enumerate(grid_points(axes)):
        params = tuple((k, t) for k, t, _ in point)
        for s in range(seeds):
            run_id = f"{i:03d}-s{seed0 + s}"
            specs.append(RunSpec(run_id, params, seed0 + s, duration, tuple(base_overrides),
                                 config_path,
                                 str(runs_dir / run_id) if runs_dir is not None else None))
        cfg = load_config(config_path, specs[-1].overrides())  # a bad key names itself here
        if cfg.vehicle.kind in NO_SWEEP_FIGURES:
            raise ConfigError("vehicle.kind", NO_SWEEP_FIGURES[cfg.vehicle.kind])
    return specs


#: What a sweep worker imports to fly a run: loaded once, in the fork server the workers are
#: forked from (`local_cluster`), instead of in every worker at its first run.
WORKER_PRELOAD = ("tools.sweep_run", "tools.config", "tools.session")
#: One thread per worker for the numeric libraries (a session is single-threaded and the
#: cluster has a worker per core): set before the fork server starts, so its workers have it.
SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def local_cluster(n_workers: int | None = None) -> Any:
    """A dask LocalCluster of worker processes, one thread each (a session is single-threaded).

    The workers are forked from a fork server that has imported the session's code
    (`WORKER_PRELOAD`) — not spawned fresh, each importing numpy, OpenCV, pymavlink, filterpy
    and the project at its first run; they also stop at once at the end (a spawned worker
    takes ~2 s)."""
    import multiprocessing

    import dask
    from distributed import LocalCluster
    from distributed.utils import get_mp_context

    for k, v in SINGLE_THREADED.items():
        os.environ.setdefault(k, v)
    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        get_mp_context()  # distributed's own preload list (then extended here)
        preload = ["distributed", *WORKER_PRELOAD]
        multiprocessing.get_context("forkserver").set_forkserver_preload(preload)
        return LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                            processes=True, dashboard_address=None)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A distributed Client: on `scheduler` if given, else on a fresh LocalCluster."""
    from distributed import Client

    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    with local_cluster(workers) as cluster, Client(cluster) as client:
        yield client


def evaluate(specs: list[RunSpec], client: Any = None, progress: bool = True,
             label: str = "runs") -> list[dict[str, Any]]:
    """Rows of `specs` (in their order): on `client`'s workers, or serially here if None."""
    on_done: Callable[[], None] = lambda: None  # noqa: E731
    bar = None
    if progress:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(),
                       TimeElapsedColumn(), TimeRemainingColumn(), transient=False)
        task = bar.add_task(label, total=len(specs))
        on_done = lambda: bar.advance(task)  # noqa: E731
        bar.start()
    try:
        if client is None:
            rows = []
            for s in specs:
                rows.append(run_one(s))
                on_done()
            return rows
        return _evaluate_dask(specs, client, on_done)
    finally:
        if bar is not None:
            bar.stop()


def _evaluate_dask(specs: list[RunSpec], client: Any,
                   on_done: Callable[[], None]) -> list[dict[str, Any]]:
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    client.run(_one_opencv_thread)
    # Longest runs first (the last runs to finish then are short ones: less time with a
    # worker idle at the end); the rows keep the grid's order.
    order = sorted(specs, key=run_cost, reverse=True)
    futures = client.map(run_one, order, pure=False,
                         key=[f"sitl-run-{token}-{s.run_id}" for s in order])
    position = {s.run_id: i for i, s in enumerate(specs)}
    index = {f.key: position[s.run_id] for f, s in zip(futures, order, strict=True)}
    rows: list[dict[str, Any] | None] = [None] * len(specs)
    for fut in as_completed(futures):
        i = index[fut.key]
        try:
            rows[i] = fut.result()
        except Exception as e:  # the worker died (KilledWorker) or could not unpickle
            rows[i] = crashed_row(specs[i], f"worker failed: {type(e).__name__}: {e}")
        on_done()
        fut.release()
    return [r for r in rows if r is not None]


def _one_opencv_thread() -> None:
    """On a worker: OpenCV's own thread pool off (a run is single-threaded and the cluster
    has a worker per core: more threads only contend; the results do not depend on it)."""
    import cv2

    cv2.setNumThreads(1)


def run_cost(spec: RunSpec) -> float:
    """A run's relative cost, for the order runs start in: its duration, × 4 when it flies
    the stereo vision path (rendering and vision: ≈ 4× the ideal sensor's CPU time)."""
    ideal = any(o.replace(" ", "") in ("session.position_source=ideal",
                                       "session.position_source=\"ideal\"")
                for o in spec.overrides())
    return spec.duration_s * (1.0 if ideal else 4.0)


def columns(keys: list[str]) -> list[str]:
    """runs.csv columns: run_id, the grid keys, seed, duration_s, then the figures."""
    return ["run_id", *keys, "seed", "duration_s", *FIGURES]


def summary_table(rows: list[dict[str, Any]], keys: list[str]) -> Any:
    """A rich Table: per grid point, runs, crashed, median/max rms_xy, max tilt, latency."""
    from rich.table import Table

    t = Table(title="sweep: median over seeds (max)")
    short = [k.rsplit(".", 1)[-1] for k in keys]
    for k, name in zip(keys, short, strict=True):
        t.add_column(name if short.count(name) == 1 else k, no_wrap=True)
    for c in ("runs", "crashed", "rms_xy mm", "rms_z mm", "max tilt deg", "located",
              "e2e p50 ms"):
        t.add_column(c, justify="right", no_wrap=True)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)

    def stat(rs: list[dict], name: str, scale: float = 1.0, with_max: bool = True) -> str:
        v = [r[name] * scale for r in rs if not r["crashed"] and r[name] is not None]
        if not v:
            return "–"
        text = f"{statistics.median(v):.3g}"
        return text + (f" ({max(v):.3g})" if with_max and len(v) > 1 else "")

    for point, rs in groups.items():
        t.add_row(*(str(v) for v in point), str(len(rs)),
                  str(sum(1 for r in rs if r["crashed"])),
                  stat(rs, "rms_xy_m", 1000), stat(rs, "rms_z_m", 1000),
                  stat(rs, "max_tilt_deg"), stat(rs, "vision_located_fraction", 1, False),
                  stat(rs, "e2e_latency_p50_ms", 1, False))
    return t


def run_sweep(axes: list[GridAxis], seeds: int, duration_s: float | None, out: Path,
              base_overrides: list[str] | None = None, config_path: str | None = None,
              client: Any = None, keep_runs: bool = False, progress: bool = True,
              plot: bool = True) -> dict[str, Any]:
    """Run the sweep on `client` (serially if None), write DIR; returns the sweep record."""
    from tools.sweep_csv import write_runs
    from tools.sweep_plot import plot_sweep

    base = list(base_overrides or [])
    specs = build_specs(axes, seeds, duration_s, base, config_path,
                        out / "runs" if keep_runs else None)
    out.mkdir(parents=True, exist_ok=True)
    keys = [a.key for a in axes]
    wall0 = time.perf_counter()
    rows = evaluate(specs, client, progress, label=f"sweep {out}")
    wall = time.perf_counter() - wall0
    workers = len(client.nthreads()) if client is not None else 1
    write_runs(out / "runs.csv", rows, columns(keys))
    record = {
        "grid": {a.key: list(a.texts) for a in axes},
        "seeds": sorted({s.seed for s in specs}),
        "duration_s": specs[0].duration_s,
        "base_overrides": base,
        "config": config_path,
        "runs": len(rows),
        "crashed": sum(1 for r in rows if r["crashed"]),
        "workers": workers,
        "wall_time_s": wall,
        "runs_per_minute": 60.0 * len(rows) / wall if wall > 0 else None,
        "commands": {s.run_id: s.command(f"runs/rerun-{s.run_id}") for s in specs},
    }
    with open(out / "sweep.json", "w", encoding="utf-8") as f:
        json.dump(record, f, indent=2)
        f.write("\n")
    if plot:
        plot_sweep(rows, keys, out / "sweep.png",
                   title=f"{len(rows)} runs, {specs[0].duration_s:g} s each"
                         + (f", {' '.join(base)}" if base else ""))
    record["rows"] = rows
    return record


def add_parser(sub: Any) -> None:
    """The `sweep` subcommand of `sitl`."""
    p = sub.add_parser("sweep", help="in-process sessions over a grid × seeds, on dask",
                       formatter_class=DefaultsHelpFormatter)
    p.add_argument("--grid", action="append", default=[], required=True,
                   metavar="SECTION.KEY=V1,V2,...", help="a swept key and its values")
    p.add_argument("--seeds", type=int, default=1, help="seeds per grid point (session.seed + k)")
    p.add_argument("--duration", type=float, help="seconds of flight per run")
    p.add_argument("--out", default="runs/sweep", help="directory for runs.csv, sweep.png, …")
    p.add_argument("--config", help="TOML file (default: embedded paper defaults)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override one config value in every run")
    p.add_argument("--scheduler", help="address of an existing dask scheduler (tcp://HOST:PORT)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: cores)")
    p.add_argument("--keep-runs", action="store_true",
                   help="write each run's session directory to DIR/runs/<id>/")
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar")


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run `sitl sweep`; ConfigError propagates (exit 2, before anything starts)."""
    from rich.console import Console

    axes = parse_grid(args.grid)
    out = Path(args.out)
    # Validate everything before a cluster starts.
    build_specs(axes, args.seeds, args.duration, list(args.overrides), args.config)
    with dask_client(args.scheduler, args.workers) as client:
        rec = run_sweep(axes, args.seeds, args.duration, out, list(args.overrides), args.config,
                        client, args.keep_runs, args.progress)
    con = Console()
    if not con.is_terminal:  # a log or a pipe: do not squeeze the table into 80 columns
        con = Console(width=160)
    con.print(summary_table(rec["rows"], [a.key for a in axes]))
    con.print(f"{rec['runs']} runs ({rec['crashed']} crashed) of {rec['duration_s']:g} s in "
              f"{rec['wall_time_s']:.1f} s wall on {rec['workers']} workers: "
              f"{rec['runs_per_minute']:.1f} runs/min")
    for r in rec["rows"]:
        if r["crashed"]:
            con.print(f"[red]crashed[/red] {r['run_id']}: {r['error']}", highlight=False)
    con.print(f"written: {out}/runs.csv, {out}/sweep.json, {out}/sweep.png")
    return 0
