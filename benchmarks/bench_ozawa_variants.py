"""The remedy decision of seed 001 by evidence: Table 2's seven cases × readings × variants.

Each case comes from configs/ozawa/caseN.toml (Table 2's d1, d2, γ, vision period, noise);
a *reading* replaces the poses B and C, a *variant* the friction's first-power term (a) and
the law's options (b)–(d). Every run is measured by firmware_sim.ozawa_outcomes and printed as one
row of a Markdown table (docs/seed001_ibvs.md §7 quotes it), with the machine it ran on.

    .venv/bin/python -m benchmarks.bench_ozawa_variants                 # everything (~1 h)
    .venv/bin/python -m benchmarks.bench_ozawa_variants --readings H --variants a --cases 1,2
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.machine import describe  # noqa: E402
from firmware_sim.control.ibvs_controller import IbvsLawOptions  # noqa: E402
from firmware_sim.ozawa_outcomes import TABLE_HEADER, outcome  # noqa: E402
from tools.ibvs_harness import IbvsCase, Pose, load_case, run_case  # noqa: E402

#: Table 2: (initial point, final point) of each case.
POINTS = {1: ("B", "A"), 2: ("B", "A"), 3: ("B", "A"), 4: ("B", "A"), 5: ("A", "B"),
          6: ("B", "A"), 7: ("A", "C")}

A = Pose((0.0, 0.0, 0.5), 0.0)
#: Readings of Table 2's points B and C (A is unambiguous).
READINGS = {
    "printed": {"A": A, "B": Pose((0.5, 0.5, 5.5), 0.2 * math.pi), "C": Pose((0.0, 0.5, 5.5))},
    "C0.5": {"A": A, "B": Pose((0.5, 0.5, 5.5), 0.2 * math.pi), "C": Pose((0.0, 0.5, 0.5))},
    "H": {"A": A, "B": Pose((0.5, 0.5, 0.55), 0.2 * math.pi), "C": Pose((0.0, 0.5, 0.55))},
    # the configs' reading: B at 0.55 m, C in A's horizontal plane (§6's words for case 7)
    "HC": {"A": A, "B": Pose((0.5, 0.5, 0.55), 0.2 * math.pi), "C": Pose((0.0, 0.5, 0.5))},
}

C1 = 4.0  # N·s/m: remedy (a)'s first-power friction
VARIANTS: dict[str, dict] = {
    "P": {"c1": 0.0, "law": IbvsLawOptions()},
    "a": {"c1": C1, "law": IbvsLawOptions()},
    "b": {"c1": 0.0, "law": IbvsLawOptions(derotate="horizontal")},
    "ab": {"c1": C1, "law": IbvsLawOptions(derotate="horizontal")},
    "ab'": {"c1": C1, "law": IbvsLawOptions(derotate="all")},
    "c": {"c1": 0.0, "law": IbvsLawOptions(spring_margin=2.0)},
    "ac": {"c1": C1, "law": IbvsLawOptions(spring_margin=2.0)},
    "d": {"c1": 0.0, "law": IbvsLawOptions(image_rate_tau_s=0.3)},
    "bd": {"c1": 0.0, "law": IbvsLawOptions(derotate="horizontal", image_rate_tau_s=0.3)},
}


def variant_case(n: int, reading: str, variant: str, duration_s: float) -> IbvsCase:
    """Case n of Table 2 under a reading of its points and a variant of plant and law."""
    base = load_case(ROOT / "configs" / "ozawa" / f"case{n}.toml")
    s, g = POINTS[n]
    pts = READINGS[reading]
    v = VARIANTS[variant]
    return replace(base, name=f"{n} {reading} {variant}", start=pts[s], goal=pts[g],
                   duration_s=duration_s, plant=replace(base.plant, c1=v["c1"], c2=0.0),
                   law=v["law"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readings", default=",".join(READINGS))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--cases", default="1,2,3,4,5,6,7")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--tail", type=float, default=None,
                    help="start of the residual window (s); default: the last third")
    args = ap.parse_args(argv)
    print(describe(), flush=True)
    print(TABLE_HEADER, flush=True)
    for reading in args.readings.split(","):
        for variant in args.variants.split(","):
            for n in (int(c) for c in args.cases.split(",")):
                case = variant_case(n, reading, variant, args.duration)
                t0 = time.perf_counter()
                log = run_case(case)
                row = outcome(log, case, args.tail).row()
                print(f"{row} <!-- {time.perf_counter() - t0:.0f} s -->", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
