"""`sitl sweep`: rows, crashed runs, reproducibility of a row, the plot, bad keys (exit 2).

One LocalCluster (2 worker processes, built by the same `local_cluster` the CLI uses) serves
the whole module; runs are 2 s of flight, so the module stays around 20 s on two cores.
"""

from __future__ import annotations

import json
import math
import shlex

import pytest

from tools.config import load_config
from tools.sitl_cli import main
from tools.sweep import dask_client, local_cluster, run_sweep
from tools.sweep_csv import read_runs
from tools.sweep_grid import parse_grid, split_values
from tools.sweep_run import FIGURES, HOST_DEPENDENT, summary_figures

SHORT = ["session.settle_window_s=0.5"]  # 2 s flights: take hover figures after 0.5 s
IDEAL = "session.position_source=ideal"


@pytest.fixture(scope="module")
def client():
    from distributed import Client

    with local_cluster(2) as cluster, Client(cluster) as c:
        yield c


def test_split_values_and_alias() -> None:
    assert split_values("0,1.5, 2") == ["0", "1.5", "2"]
    assert split_values('[0,1.4,0.6],[0,1.4,1.0]') == ["[0,1.4,0.6]", "[0,1.4,1.0]"]
    assert split_values('"a,b",c') == ['"a,b"', "c"]
    axis = parse_grid(["modem.latency_ms=0,250"])[0]
    assert axis.values == (0, 250)
    assert load_config(overrides=["modem.latency_ms=250"]).modem.propagation_us == 250_000


def test_stereo_sweep_rows_plot_and_reproducible_row(client, tmp_path) -> None:
    """The default (stereo vision) path: 2 × 2 grid; a row re-run by `sitl run` is equal."""
    axes = parse_grid(["modem.latency_ms=0,150", "camera.pixel_noise_px=0,0.02"])
    out = tmp_path / "sweep"
    rec = run_sweep(axes, 1, 2.0, out, SHORT, client=client, progress=False)
    rows = read_runs(out / "runs.csv")
    assert len(rows) == 4 and rec["runs"] == 4 and rec["workers"] == 2
    assert [(r["modem.latency_ms"], r["camera.pixel_noise_px"]) for r in rows] == \
        [(0, 0), (0, 0.02), (150, 0), (150, 0.02)]
    for r in rows:
        assert r["seed"] == 7 and r["duration_s"] == 2.0 and r["crashed"] is False, r
        assert r["position_source"] == "stereo"
        for k in ("rms_xy_m", "rms_z_m", "max_tilt_deg", "vision_rms_error_m",
                  "lateral_loop_hz", "attitude_loop_hz", "e2e_latency_p50_ms",
                  "modem_latency_p99_ms", "wall_time_s"):
            assert isinstance(r[k], float) and math.isfinite(r[k]), (k, r)
        assert r["vision_located_fraction"] > 0.5
    # 150 ms more modem propagation (5 ms → 150 ms) shows in the end-to-end latency.
    assert rows[2]["e2e_latency_p50_ms"] - rows[0]["e2e_latency_p50_ms"] == pytest.approx(150)
    # The CSV reads back to exactly the in-memory rows (repr floats).
    for mem, disk in zip(rec["rows"], rows, strict=True):
        assert {k: mem[k] for k in FIGURES} == {k: disk[k] for k in FIGURES}
    assert (out / "sweep.png").stat().st_size > 10_000
    commands = json.loads((out / "sweep.json").read_text())["commands"]

    row = rows[3]
    argv = shlex.split(commands[row["run_id"]])[1:]
    argv[argv.index("--out") + 1] = str(tmp_path / "rerun")
    assert main(argv) == 0
    summary = json.loads((tmp_path / "rerun" / "summary.json").read_text())
    timing = json.loads((tmp_path / "rerun" / "timing.json").read_text())
    again = summary_figures(summary, timing["end_to_end_ms"]["total"])
    for k, v in again.items():
        if k not in HOST_DEPENDENT:
            assert row[k] == v, k


def test_failing_run_is_a_crashed_row(client, tmp_path) -> None:
    """A session that raises (an unknown pyserial URL) is a row; the other runs complete."""
    axes = parse_grid(["imu.serial_url=loop://,bogus://nowhere"])
    rec = run_sweep(axes, 2, 2.0, tmp_path, [IDEAL, *SHORT], client=client, progress=False)
    rows = read_runs(tmp_path / "runs.csv")
    assert [r["seed"] for r in rows] == [7, 8, 7, 8]
    assert [r["crashed"] for r in rows] == [False, False, True, True]
    assert rec["crashed"] == 2
    for r in rows[2:]:
        assert "bogus" in r["error"] and r["rms_xy_m"] is None
    for r in rows[:2]:
        assert r["position_source"] == "ideal" and r["error"] is None
        assert math.isfinite(r["rms_xy_m"]) and r["vision_located_fraction"] is None
    assert rows[0]["rms_xy_m"] != rows[1]["rms_xy_m"]  # two seeds, two flights


def test_cli_sweep_on_a_scheduler(client, tmp_path, capsys) -> None:
    out = tmp_path / "cli"
    rc = main(["sweep", "--grid", "modem.latency_ms=0,100", "--seeds", "2", "--duration", "2",
               "--set", IDEAL, "--set", SHORT[0], "--scheduler", client.scheduler.address,
               "--out", str(out), "--no-progress", "--keep-runs"])
    assert rc == 0
    rows = read_runs(out / "runs.csv")
    assert len(rows) == 4 and not any(r["crashed"] for r in rows)
    assert [r["seed"] for r in rows] == [7, 8, 7, 8]
    for r in rows:  # --keep-runs: each run's session directory, with its figures
        kept = json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())
        assert kept["hover"]["rms_xy_m"] == r["rms_xy_m"]
    text = capsys.readouterr().out
    assert "runs/min" in text and "latency_ms" in text


@pytest.mark.parametrize("grid,key", [("modem.latncy_ms=1,2", "modem.latncy_ms"),
                                      ("camera.pixel_noise_px=0,-1", "camera.pixel_noise_px"),
                                      ("modem.latency_ms=0,-5", "modem.latency_ms")])
def test_bad_grid_key_exits_2_before_starting(tmp_path, capsys, grid, key) -> None:
    out = tmp_path / "never"
    assert main(["sweep", "--grid", grid, "--out", str(out)]) == 2
    assert f"'{key}'" in capsys.readouterr().err
    assert not out.exists()


def test_a_landing_sweep_is_refused_naming_why_before_starting(tmp_path, capsys) -> None:
    """A sweep row describes a hover or a tracking/servoing run, not a touchdown: a landing
    config is refused up front (exit 2, the key and where to go), never 2 crashed rows."""
    out = tmp_path / "never"
    assert main(["sweep", "--config", "configs/landing.toml", "--grid",
                 "landing.noise.correspondence_px=0,1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "'vehicle.kind'" in err and "bench_landing.py" in err
    assert not out.exists()


def test_serial_client_is_optional(tmp_path) -> None:
    """`client=None` runs serially in this process (what `sitl margin` uses for one seed)."""
    rec = run_sweep(parse_grid(["ideal_sensor.noise_m=0.001"]), 1, 1.0, tmp_path,
                    [IDEAL, *SHORT], progress=False, plot=False)
    assert rec["runs"] == 1 and rec["workers"] == 1 and not rec["rows"][0]["crashed"]
    assert dask_client  # the CLI's context manager (exercised by the benchmark and demo)
