"""The full fuzz: 100 000 hostile datagrams at a realtime session's modem and GCS ports.

    .venv/bin/python benchmarks/bench_fuzz.py [--inputs N] [--duration S] [--out DIR]

Prints the figures of `tools.fuzz.run_fuzz`: inputs/s fired, rejections by cause, inputs
valid by chance, datagrams the kernel dropped, the hover under fuzz and every check. Also
times the vehicle-side judging alone (in process, no sockets): µs per hostile input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from tools.fuzz import HostileInputs, run_fuzz  # noqa: E402


def judging_cost_us(n: int = 20_000) -> float:
    """µs per hostile input through MCU2's radio checks (decode, verdict, plausibility)."""
    from tools.config import load_config
    from tools.session import InProcessSession

    s = InProcessSession(load_config(None, ['session.position_source="ideal"',
                                            "session.duration_s=0.1"]))
    v = s.vehicle
    gen = HostileInputs(seed=11)
    inputs = [gen.next()[0] for _ in range(n)]
    t0 = time.perf_counter()
    for d in inputs:
        v._uplink_arrives(d, 0)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--out", default="runs/bench_fuzz")
    args = ap.parse_args()
    print(describe())
    print(f"vehicle-side judging: {judging_cost_us():.1f} µs per hostile input")
    fig = run_fuzz(args.inputs, args.duration, Path(args.out), seed=1)
    print(json.dumps(fig, indent=2))
    print(f"{fig['hostile_total']} hostile inputs in {fig['send_span_s']:.1f} s "
          f"({fig['inputs_per_s']:.0f}/s); valid by chance {fig['valid_by_chance']}; "
          f"kernel-dropped {fig['loopback_dropped']}; ok={fig['ok']}")
    return 0 if fig["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
