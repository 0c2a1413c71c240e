"""`sitl margin`: the largest value of one parameter at which the hover stays within bounds.

    sitl margin --param KEY --range LO,HI [--criterion performance|stability]
                [--bounds rms_xy_m=0.03,max_tilt_deg=5 …] [--tol X]
                [--seeds N] [--duration S] [--set K=V]… [--config FILE] [--out DIR]
                [--scheduler tcp://HOST:PORT] [--workers N]

Bisection on KEY over [LO, HI], assuming the hover gets worse as KEY grows (a latency, a
noise). Two criteria:
- performance (default): a value *passes* when every seed's run is not crashed and each
  bounded figure is ≤ its limit;
- stability: a value passes when no seed's run diverges — tilts past 45°, ends more than
  0.5 m from the setpoint, or loses the target from the cameras' view for good
  (`tools.sweep_run.divergence`); the bounds are not used. The distance between the two
  margins is how far the aircraft still flies after it stops flying well.

LO must pass (else there is no margin); if HI passes the margin is ≥ HI; otherwise the
bracket [pass, fail] is halved until it is narrower than `--tol` (default (HI − LO)/100), and
the margin is the largest passing value, printed with the bracketing pass and fail runs.

Default bounds are the paper hover's acceptance bounds the integration tests use:
rms_xy_m ≤ 0.03, rms_z_m ≤ 0.03, max_tilt_deg ≤ 5. Any numeric `runs.csv` column can be
bounded (`e2e_latency_p99_ms=200`, `vision_rms_error_m=0.01`, …). Each evaluation flies
`--seeds` runs (session.seed + k) through `tools.sweep_run.run_one`, serially in this process
for one seed, on dask (a LocalCluster or `--scheduler`) for several.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.cli_format import DefaultsHelpFormatter
from protocol.config import ConfigError
from tools.sweep_run import FIGURES, HOST_DEPENDENT, RunSpec

DEFAULT_BOUNDS: dict[str, float] = {"rms_xy_m": 0.03, "rms_z_m": 0.03, "max_tilt_deg": 5.0}


@dataclass
class Evaluation:
    """One value of the parameter: pass or fail, why, and its runs' rows."""

    value: float
    passed: bool
    reason: str
    rows: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class MarginResult:
    """The margin (None when LO already fails) and the runs that bracket it."""

    margin: float | None
    passed: Evaluation | None  # the largest passing value
    failed: Evaluation | None  # the smallest failing value (None when HI passes)
    evaluations: list[Evaluation]


def parse_bounds(texts: list[str]) -> dict[str, float]:
    """`name=limit[,name=limit…]` options → {figure: limit}; unknown figures raise."""
    if not texts:
        return dict(DEFAULT_BOUNDS)
    numeric = [f for f in FIGURES if f not in ("crashed", "error", "position_source", "worker",
                                                "target_lost",
                                                *HOST_DEPENDENT)]
    out: dict[str, float] = {}
    for text in texts:
        for part in filter(None, (p.strip() for p in text.split(","))):
            name, _, limit = part.partition("=")
            name = name.strip()
            if name not in numeric:
                raise ConfigError(f"--bounds {name}",
                                  f"unknown figure (known: {', '.join(numeric)})")
            try:
                out[name] = float(limit)
            except ValueError:
                raise ConfigError(f"--bounds {name}", f"limit {limit!r} is not a number") from None
    return out


CRITERIA = ("performance", "stability")


def check(rows: list[dict[str, Any]], bounds: dict[str, float]) -> tuple[bool, str]:
    """(passed, reason): every row not crashed (not diverged) and each bounded figure ≤ its
    limit (no bounds: the stability criterion)."""
    for r in rows:
        if r["crashed"]:
            return False, f"seed {r['seed']} crashed: {r['error']}"
        for name, limit in bounds.items():
            v = r.get(name)
            if v is None or not math.isfinite(v) or v > limit:
                return False, f"seed {r['seed']}: {name} {v:.4g} > {limit:g}" if v is not None \
                    else f"seed {r['seed']}: no {name}"
    return True, "within bounds"


def bisect_margin(evaluate: Callable[[float], Evaluation], lo: float, hi: float, tol: float,
                  integer: bool = False) -> MarginResult:
    """The largest passing value in [lo, hi] to within `tol` (see the module docstring)."""
    if not hi > lo:
        raise ConfigError("--range", f"HI must be > LO, got {lo:g},{hi:g}")
    if not tol > 0:
        raise ConfigError("--tol", f"must be > 0, got {tol:g}")
    evals = [evaluate(lo)]
    if not evals[0].passed:
        return MarginResult(None, None, evals[0], evals)
    evals.append(evaluate(hi))
    if evals[1].passed:
        return MarginResult(hi, evals[1], None, evals)
    good, bad = evals
    while bad.value - good.value > tol:
        mid = (good.value + bad.value) / 2
        if integer:
            mid = float(math.floor(mid))
            if mid <= good.value:
                break
        e = evaluate(mid)
        evals.append(e)
        if e.passed:
            good = e
        else:
            bad = e
    return MarginResult(good.value, good, bad, evals)


def is_integer_key(key: str, config_path: str | None, overrides: list[str]) -> bool:
    """Whether KEY holds an integer (then values are rounded down to whole numbers)."""
    from protocol.config_aliases import ALIASES
    from tools.config import load_config

    if key in ALIASES:
        return False
    node: Any = load_config(config_path, overrides)
    for part in key.split("."):
        if not hasattr(node, part):
            raise ConfigError(key, "unknown key")
        node = getattr(node, part)
    return isinstance(node, int) and not isinstance(node, bool)


def value_text(value: float, integer: bool) -> str:
    """The `--set` text of a value (whole numbers for integer keys)."""
    return str(int(value)) if integer else repr(float(value))


class SessionEvaluator:
    """Evaluate a parameter value by flying `seeds` in-process runs (serially or on dask)."""

    def __init__(self, key: str, bounds: dict[str, float], seeds: int, duration_s: float | None,
                 overrides: list[str], config_path: str | None = None, integer: bool = False,
                 client: Any = None, progress: bool = False) -> None:
        from tools.sweep import base_seed_and_duration

        self.key, self.bounds, self.integer = key, bounds, integer
        self.overrides, self.config_path = list(overrides), config_path
        self.client, self.progress = client, progress
        seed0, dur0 = base_seed_and_duration(config_path, self.overrides)
        self.seeds = [seed0 + k for k in range(seeds)]
        self.duration_s = float(duration_s if duration_s is not None else dur0)
        self.step = 0

    def specs(self, value: float) -> list[RunSpec]:
        """The runs of one value (validated: a bad value raises ConfigError naming KEY)."""
        from tools.config import load_config

        params = ((self.key, value_text(value, self.integer)),)
        specs = [RunSpec(f"m{self.step:02d}-s{s}", params, s, self.duration_s,
                         tuple(self.overrides), self.config_path) for s in self.seeds]
        load_config(self.config_path, specs[0].overrides())
        return specs

    def __call__(self, value: float) -> Evaluation:
        from tools.sweep import evaluate

        specs = self.specs(value)
        self.step += 1
        rows = evaluate(specs, self.client, self.progress, label=f"{self.key}={value:g}")
        passed, reason = check(rows, self.bounds)
        return Evaluation(value, passed, reason, rows)


def _worst(rows: list[dict[str, Any]], name: str) -> float | None:
    v = [r[name] for r in rows if r.get(name) is not None]
    return max(v) if v else None


def describe(e: Evaluation, bounds: dict[str, float]) -> str:
    """One line: value, PASS/FAIL, worst figure over seeds per bound, reason."""
    figs = []
    for name in dict.fromkeys([*bounds, "rms_xy_m", "max_tilt_deg"]):
        w = _worst(e.rows, name)
        figs.append(f"{name} {w:.4g}" if w is not None else f"{name} –")
    return (f"{e.value:>10.10g}  {'PASS' if e.passed else 'FAIL'}  " + ", ".join(figs)
            + ("" if e.passed else f"  ({e.reason})"))


def add_parser(sub: Any) -> None:
    """The `margin` subcommand of `sitl`."""
    p = sub.add_parser("margin", help="bisect the largest parameter value that keeps the "
                                      "hover within bounds",
                       formatter_class=DefaultsHelpFormatter)
    p.add_argument("--param", required=True, metavar="SECTION.KEY", help="the parameter")
    p.add_argument("--range", required=True, metavar="LO,HI", help="search interval")
    p.add_argument("--criterion", choices=CRITERIA, default="performance",
                   help="performance: within --bounds; stability: does not diverge (tilt "
                        "> 45 deg, ends > 0.5 m away, target lost for good) (default: "
                        "%(default)s)")
    p.add_argument("--bounds", action="append", default=[], metavar="FIGURE=LIMIT,...",
                   help="limits of the performance criterion (default: "
                        "rms_xy_m=0.03,rms_z_m=0.03,max_tilt_deg=5)")
    p.add_argument("--tol", type=float, help="bracket width to stop at (default (HI-LO)/100)")
    p.add_argument("--seeds", type=int, default=1, help="runs per value (all must pass)")
    p.add_argument("--duration", type=float, help="seconds of flight per run")
    p.add_argument("--config", help="TOML file (default: embedded paper defaults)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override one config value in every run")
    p.add_argument("--out", help="write margin.json here")
    p.add_argument("--scheduler", help="dask scheduler address (default: serial for 1 seed, "
                                       "a LocalCluster for several)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes")


def cmd_margin(args: argparse.Namespace) -> int:
    """Run `sitl margin`; ConfigError propagates (exit 2, before anything flies)."""
    from contextlib import nullcontext

    from tools.sweep import dask_client

    try:
        lo, hi = (float(v) for v in args.range.split(","))
    except ValueError:
        raise ConfigError("--range", f"expected LO,HI, got {args.range!r}") from None
    if args.criterion == "stability":
        if args.bounds:
            raise ConfigError("--bounds", "not used with --criterion stability")
        bounds: dict[str, float] = {}
    else:
        bounds = parse_bounds(args.bounds)
    if args.seeds < 1:
        raise ConfigError("--seeds", "must be ≥ 1")
    tol = args.tol if args.tol is not None else (hi - lo) / 100
    overrides = list(args.overrides)
    integer = is_integer_key(args.param, args.config, overrides)
    use_dask = args.scheduler or args.workers or args.seeds > 1
    ctx = dask_client(args.scheduler, args.workers) if use_dask else nullcontext(None)
    with ctx as client:
        ev = SessionEvaluator(args.param, bounds, args.seeds, args.duration, overrides,
                              args.config, integer, client)
        ev.specs(lo), ev.specs(hi)  # validate both ends before flying
        print(f"margin of {args.param} in [{lo:g}, {hi:g}], tol {tol:g}, "
              f"{len(ev.seeds)} seed(s) {ev.seeds}, {ev.duration_s:g} s per run; "
              + ("criterion: stability (no divergence)" if not bounds else "bounds "
                 + ", ".join(f"{k} ≤ {v:g}" for k, v in bounds.items())), flush=True)

        def logged(value: float) -> Evaluation:
            e = ev(value)
            print(describe(e, bounds), flush=True)
            return e

        res = bisect_margin(logged, lo, hi, tol, integer)
    if res.margin is None:
        print(f"no margin: {args.param} = {lo:g} already fails ({res.failed.reason})")
    elif res.failed is None:
        print(f"margin: {args.param} ≥ {hi:g} (HI passes; widen --range)")
    else:
        print(f"margin: {args.param} = {res.margin:.10g} (passes; fails at "
              f"{res.failed.value:.10g}, bracket {res.failed.value - res.margin:.10g})")
    for label, e in (("pass", res.passed), ("fail", res.failed)):
        if e is not None:
            print(f"  {label}: {describe(e, bounds)}")
            print(f"        rerun: {_spec_of(e, args, integer, bounds).command()}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        rec = {"param": args.param, "range": [lo, hi], "tol": tol,
               "criterion": args.criterion, "bounds": bounds,
               "seeds": ev.seeds, "duration_s": ev.duration_s, "overrides": overrides,
               "margin": res.margin,
               "passed": res.passed.value if res.passed else None,
               "failed": res.failed.value if res.failed else None,
               "evaluations": [{"value": e.value, "passed": e.passed, "reason": e.reason,
                                "rows": e.rows} for e in res.evaluations]}
        with open(out / "margin.json", "w", encoding="utf-8") as f:
            json.dump(rec, f, indent=2)
            f.write("\n")
        print(f"written: {out}/margin.json")
    return 0


def _spec_of(e: Evaluation, args: argparse.Namespace, integer: bool,
             bounds: dict[str, float]) -> RunSpec:
    """The run to show for an evaluation: its first failing seed, else its first seed."""
    r = next((r for r in e.rows if not check([r], bounds)[0]), e.rows[0])
    return RunSpec(r["run_id"], ((args.param, value_text(e.value, integer)),), r["seed"],
                   r["duration_s"], tuple(args.overrides), args.config)
