"""The full fuzz at the default modem: 100 000 hostile datagrams at a realtime session's modem
and GCS ports, against the same session without them.

    .venv/bin/python benchmarks/bench_fuzz.py [--inputs N] [--duration S] [--runs K]
                                              [--no-fast-row] [--out DIR]

For each of `--runs` repetitions (medians are printed) it flies, at the default 57 600 baud:
the session without hostile input (the baseline), then the same session under `--inputs`;
and, as an extra row, the flood at 2 Mbaud (`tools.fuzz.FAST_MODEM_BAUD`: the radio port's
flood fits the wire, so every input there reaches the parser). Per row: the hover, whether
every input was accounted for, where the inputs went, and the exposure → MCU2 latency of the
fixes used (p50/p99 of the total to the PWM write; issue 12: flood p99 within 10 ms of the
baseline's). Also times the vehicle-side judging alone (in process, no sockets).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.machine import describe  # noqa: E402
from tools.fuzz import FAST_MODEM_BAUD, HostileInputs, run_fuzz  # noqa: E402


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
        v.radio.arrives(d, 0)
    cost = (time.perf_counter() - t0) / n * 1e6
    v.close()
    return cost


def row(fig: dict) -> dict:
    """The figures of one run that the table shows."""
    h = fig["hover"]
    lat = fig.get("fix_latency_ms", {}).get("total", {})
    checks = fig["checks"]
    return {
        "rms_xy_mm": h["rms_xy_m"] * 1e3, "rms_z_mm": h["rms_z_m"] * 1e3,
        "tilt_deg": h["max_tilt_deg"],
        "accounted": all(v for k, v in checks.items() if k != "hover"),
        "hover_ok": checks["hover"], "host_kept_real_time": fig["host_kept_real_time"],
        "lat_p50_ms": lat.get("p50"), "lat_p99_ms": lat.get("p99"),
        "radio_judged": fig["radio_port"]["judged"],
        "radio_overflow": fig["radio_port"]["transmitter_overflow"],
        "gcs_judged": fig["gcs_port"]["judged"], "gcs_forwarded": fig["gcs_port"]["forwarded"],
        "modem_up_rejected": sum(v for k, v in fig["rejected"].items()
                                 if k.startswith("modem_up.")),
        "kernel_dropped": fig["loopback_dropped"], "inputs_per_s": fig["inputs_per_s"],
    }


def median_row(rows: list[dict]) -> dict:
    out = {}
    for k in rows[0]:
        vals = [r[k] for r in rows]
        if all(isinstance(v, bool) for v in vals):
            out[k] = all(vals)
        elif all(isinstance(v, int | float) and v is not None for v in vals):
            out[k] = statistics.median(vals)
        else:
            out[k] = vals
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-fast-row", action="store_true", help="skip the 2 Mbaud row")
    ap.add_argument("--out", default="runs/bench_fuzz")
    args = ap.parse_args()
    print(describe())
    print(f"vehicle-side judging: {judging_cost_us():.1f} µs per hostile input")
    cases = [("57 600 baud, no flood", 0, []),
             ("57 600 baud, flood", args.inputs, [])]
    if not args.no_fast_row:
        cases.append(("2 Mbaud, flood", args.inputs, [f"modem.baud={FAST_MODEM_BAUD}"]))
    rows: dict[str, list[dict]] = {name: [] for name, _, _ in cases}
    ok = True
    for k in range(args.runs):
        for name, n, ov in cases:
            out = Path(args.out) / f"run{k}" / name.replace(" ", "_").replace(",", "")
            fig = run_fuzz(n, args.duration, out, seed=1 + k, overrides=ov)
            r = row(fig)
            rows[name].append(r)
            ok = ok and fig["ok"]
            print(f"run {k} · {name}: {json.dumps(r)}", flush=True)
    print(f"\nmedians of {args.runs} run(s), {args.duration:.0f} s each:")
    hdr = ("case", "rms_xy mm", "rms_z mm", "tilt °", "accounted", "fix p50 ms", "fix p99 ms",
           "radio judged/overflow", "gcs judged/forwarded", "rejected modem_up.*",
           "kernel drops")
    print(" | ".join(hdr))
    med = {name: median_row(rs) for name, rs in rows.items()}
    for name, m in med.items():
        print(" | ".join((name, f"{m['rms_xy_mm']:.1f}", f"{m['rms_z_mm']:.1f}",
                          f"{m['tilt_deg']:.2f}", str(m["accounted"]),
                          f"{m['lat_p50_ms']:.1f}", f"{m['lat_p99_ms']:.1f}",
                          f"{m['radio_judged']:.0f}/{m['radio_overflow']:.0f}",
                          f"{m['gcs_judged']:.0f}/{m['gcs_forwarded']:.0f}",
                          f"{m['modem_up_rejected']:.0f}", f"{m['kernel_dropped']:.0f}")))
    base = med["57 600 baud, no flood"]["lat_p99_ms"]
    flood = med["57 600 baud, flood"]["lat_p99_ms"]
    print(f"\nfix latency p99 under the flood − without: {flood - base:+.1f} ms "
          f"(issue 12: within 10 ms); all checks ok={ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
