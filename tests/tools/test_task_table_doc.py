"""docs/architecture.md's task table is the one the default vehicle declares (issue 13)."""

from __future__ import annotations

from tools.task_table_doc import DOC, default_task_table, documented_table, task_table_markdown


def test_the_documented_task_table_is_the_vehicles() -> None:
    specs = default_task_table()
    documented = documented_table(DOC.read_text(encoding="utf-8"))
    assert documented is not None, "docs/architecture.md lost its task-table markers"
    assert documented == task_table_markdown(specs), (
        "the vehicle's task table changed: run `python -m tools.task_table_doc --write`")


def test_the_table_holds_the_papers_rates_and_computers() -> None:
    rows = {s.name: s for s in default_task_table()}
    # seed 000: MCU1's 50 Hz attitude loop, ~18 FPS cameras, MCU2 on each fix, 1 kHz plant
    assert rows["attitude_loop"].period_us == 20_000 and rows["attitude_loop"].computer == "mcu1"
    assert rows["camera"].period_us == 55_000
    assert rows["lateral_loop"].triggered and rows["lateral_loop"].computer == "mcu2"
    assert rows["physics"].period_us == 1000
    # an ideal-sensor vehicle has no cameras but its position source at the same 55 ms
    ideal = {s.name: s for s in default_task_table(overrides=["session.position_source=ideal"])}
    assert "camera" not in ideal and ideal["position_source"].period_us == 55_000
