"""Real-time scheduling accuracy: a realtime two-process paper-hover session.

    .venv/bin/python benchmarks/bench_timing.py [--duration 60] [--runs 1]

Prints, from the session's timing.json, the attitude-loop and lateral-loop release error
(p50, p99, max, µs), their rate error in ppm, missed deadlines, and the same for every task;
with several runs, the median of each figure. Target (issue 5): attitude-loop p99 ≤ 50 µs,
mean rate error ≤ 20 ppm, zero missed deadlines.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from tools.two_process import run_two_process  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--runs", type=int, default=1)
    args = ap.parse_args()
    print(f"machine: {describe()}")
    per_task: dict[str, list[tuple]] = {}
    for i in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d)
            run_two_process("realtime", out, None, [f"session.duration_s={args.duration}",
                                                    "session.seed=7"], gcs="")
            timing = json.loads((out / "timing.json").read_text())
        for name, t in timing["tasks"].items():
            r = t["release_error_us"]
            per_task.setdefault(name, []).append(
                (r["p50"], r["p99"], r["max"], t["rate_error_ppm"] or 0.0, t["missed"]))
        print(f"  run {i + 1} done")
    print(f"{'task':16} {'p50 µs':>8} {'p99 µs':>8} {'max µs':>9} {'rate err ppm':>13} "
          f"{'missed':>7}")
    for name, rows in per_task.items():
        med = [statistics.median(col) for col in zip(*rows, strict=True)]
        print(f"{name:16} {med[0]:8.0f} {med[1]:8.0f} {med[2]:9.0f} {med[3]:13.1f} "
              f"{med[4]:7.0f}")
    print(f"(realtime session of {args.duration:.0f} s, median over {args.runs} run(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main())
