"""Profile one in-process hover: cProfile, or a flight for py-spy to attach to, and a summary.

    .venv/bin/python benchmarks/profile_session.py fly ideal 20 [--cprofile OUT.prof]
        [--pid-file F --wait 0.5] [--root CHECKOUT]
    .venv/bin/python benchmarks/profile_session.py top OUT.prof [...]
    .venv/bin/python benchmarks/profile_session.py parts RAW.txt [...]

`fly` flies the paper hover (seed 7; `ideal` = the ideal position sensor, `stereo` = the
default configuration) for the given seconds of session time; with `--cprofile` only the
flight (`InProcessSession.run`) is profiled; with `--pid-file` the process writes its pid
there once the session is built and waits `--wait` s before flying, so that a sampling
profiler attached to it records the flight and not the imports:

    /tmp/pyspy/bin/py-spy record -r 500 -o flame.svg --pid "$(cat F)"

(py-spy lives in a throwaway venv, it is not a dependency: `python -m venv /tmp/pyspy &&
/tmp/pyspy/bin/pip install py-spy`; `-f raw` writes the collapsed stacks `parts` reads.)
`top` prints the calls and the 14 functions with the most own time of cProfile files; `parts`
the share of the flight's samples in each part of the session (the outermost part on the
stack decides) from py-spy raw files. docs/profiles/README.md has the figures.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: (part, substrings of a frame that put a sample in it), outermost frame first.
PARTS = (
    ("ground station: vision + fix", ("InProcessSession._vision",)),
    ("cameras: render", ("Cameras.expose",)),
    ("physics step", ("Aircraft.step",)),
    ("MCU1 attitude loop", ("Mcu1Computer._loop",)),
    ("MCU2 lateral loop", ("Mcu2Computer._lateral",)),
    ("CAN wire (send, bus, receive, decode)", ("CanWire.",)),
    ("IMU sample, serial line, MCU1 decode", ("ImuSensor.sample", "SerialWire.")),
    ("telemetry, downlink, station decode", ("Telemetry.__call__", "Radio._downlink",
                                             "_downlink_to_station", "WakeTimer._fire")),
    ("uplink (station sender, modem, MCU2 radio)", ("_uplink", "Radio.receive",
                                                   "Radio.arrives", "radio_receive")),
    ("ideal position sensor", ("IdealPositionSource",)),
    ("truth log, hover figures", ("TruthLog.row",)),
    ("MCU2 watchdog", ("Mcu2Computer._watchdog",)),
)


def fly(kind: str, duration_s: float, cprofile: Path | None, pid_file: Path | None,
        wait_s: float) -> None:
    from tools.config import load_config
    from tools.session import InProcessSession

    overrides = [f"session.duration_s={duration_s}", "session.seed=7"]
    if kind == "ideal":
        overrides.append('session.position_source="ideal"')
    session = InProcessSession(load_config(overrides=overrides), None)
    if pid_file is not None:
        pid_file.write_text(str(os.getpid()))
        time.sleep(wait_s)
    c0 = time.process_time()
    if cprofile is not None:
        import cProfile

        prof = cProfile.Profile()
        summary = prof.runcall(session.run)
        prof.dump_stats(cprofile)
    else:
        summary = session.run()
    cpu = time.process_time() - c0
    print(f"{kind} {duration_s:g} s: {summary['real_time_factor']:.1f}x wall, "
          f"{duration_s / cpu:.1f}x CPU, load {os.getloadavg()[0]:.2f}")


def top(paths: list[str]) -> None:
    import pstats

    for path in paths:
        st = pstats.Stats(path).stats  # type: ignore[attr-defined]
        own = sum(v[2] for v in st.values())
        print(f"{path}: {sum(v[1] for v in st.values())} calls, {own:.2f} s")
        for (file, line, name), v in sorted(st.items(), key=lambda kv: -kv[1][2])[:14]:
            file = re.sub(r".*/(site-packages|python3\.\d+)/", "", file)
            file = re.sub(r"^.*?/(firmware_sim|protocol|groundstation|tools)/", r"\1/", file)
            where = f" ({file}:{line})" if not file.startswith("~") else ""
            print(f"  {100 * v[2] / own:5.1f} %  {v[1]:8d}  {name}{where}")


def part_of(frames: list[str]) -> str:
    for f in frames:
        for name, keys in PARTS:
            if any(k in f for k in keys):
                return name
    leaf = frames[-1]
    if "scheduler.py" in leaf or "clock.py" in leaf:
        return "scheduler itself (queue, booking, records)"
    return "other"


def parts(paths: list[str]) -> None:
    for path in paths:
        counts: collections.Counter[str] = collections.Counter()
        for line in open(path, encoding="utf-8"):
            stack, n = line.rsplit(" ", 1)
            frames = stack.split(";")
            if any("Scheduler.run_until" in f for f in frames):  # the flight, not the summary
                counts[part_of(frames)] += int(n)
        total = sum(counts.values())
        print(f"{path}: {total} samples in the flight (Scheduler.run_until)")
        for name, n in counts.most_common():
            print(f"  {100 * n / total:5.1f} %  {name}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly")
    f.add_argument("kind", choices=("ideal", "stereo"))
    f.add_argument("duration_s", type=float)
    f.add_argument("--cprofile", type=Path)
    f.add_argument("--pid-file", type=Path)
    f.add_argument("--wait", type=float, default=0.5)
    f.add_argument("--root", type=Path, default=ROOT,
                   help="the checkout to fly (e.g. a worktree of the previous commit)")
    for name in ("top", "parts"):
        sub.add_parser(name).add_argument("paths", nargs="+")
    args = ap.parse_args()
    if args.cmd == "fly":
        sys.path.insert(0, str(args.root.resolve()))
        fly(args.kind, args.duration_s, args.cprofile, args.pid_file, args.wait)
    elif args.cmd == "top":
        top(args.paths)
    else:
        parts(args.paths)
    return 0


if __name__ == "__main__":
    sys.exit(main())
