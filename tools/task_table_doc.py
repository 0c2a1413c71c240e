"""The vehicle's task table as Markdown, from the vehicle itself (issue 13).

    python -m tools.task_table_doc [--config FILE] [--set k=v]... [--write]

Builds the configured vehicle (`[vehicle] kind`, default the paper's octorotor) on a
`SimClock` and prints every row its parts declare (`task_table()`: name, computer, rate,
phase, budget, priority), in the order they enter the scheduler, which also orders ties at one
instant. `--write` replaces the table between the markers in `docs/architecture.md`; a test
checks that the document holds the table the default vehicle declares.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol.scheduler import TaskSpec

DOC = Path(__file__).resolve().parent.parent / "docs" / "architecture.md"
BEGIN = "<!-- task-table:begin (python -m tools.task_table_doc --write) -->"
END = "<!-- task-table:end -->"


def _row(spec: TaskSpec) -> str:
    if spec.period_us is None:
        when, phase = "triggered (data ready)", "—"
    else:
        when = f"{spec.period_us} µs ({1e6 / spec.period_us:.6g} Hz)"
        phase = f"{spec.phase_us} µs"
    budget = "—" if spec.budget_us is None else f"{spec.budget_us} µs"
    clock = "own clock view" if spec.view is not None else "session clock"
    return (f"| `{spec.name}` | {spec.computer or '—'} ({clock}) | {when} | {phase} | "
            f"{budget} | {spec.priority} |")


def task_table_markdown(specs: list[TaskSpec]) -> str:
    """The rows as a Markdown table (header included)."""
    head = ["| task | computer | period | phase | budget | priority at a tie |",
            "|---|---|---|---|---|---|"]
    return "\n".join(head + [_row(s) for s in specs])


def default_task_table(config: str | None = None,
                       overrides: list[str] | None = None) -> list[TaskSpec]:
    """The task table of the configured vehicle, as its parts declare it."""
    from firmware_sim.vehicle_sim import build_vehicle
    from protocol.clock import SimClock
    from protocol.scheduler import Scheduler
    from tools.config import load_config

    cfg = load_config(config, overrides)
    vehicle = build_vehicle(cfg, Scheduler(SimClock()), None)
    try:
        return vehicle.task_table()
    finally:
        vehicle.close()


def documented_table(text: str) -> str | None:
    """The table between the markers of `docs/architecture.md` (None without markers)."""
    if BEGIN not in text or END not in text:
        return None
    return text.split(BEGIN, 1)[1].split(END, 1)[0].strip()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="task_table_doc", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--write", action="store_true", help=f"update {DOC.name}'s table")
    args = ap.parse_args(argv)
    table = task_table_markdown(default_task_table(args.config, args.overrides))
    if not args.write:
        print(table)
        return 0
    text = DOC.read_text(encoding="utf-8")
    if documented_table(text) is None:
        print(f"task_table_doc: {DOC} has no {BEGIN!r} … {END!r} markers", file=sys.stderr)
        return 2
    head, rest = text.split(BEGIN, 1)
    DOC.write_text(head + BEGIN + "\n" + table + "\n" + END + rest.split(END, 1)[1],
                   encoding="utf-8")
    print(f"wrote the task table into {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
