"""Seed 001's vehicle as a session vehicle: configs/ozawa/caseN.toml in every mode (issue 15).

The case files are session configs (`[vehicle] kind = "ozawa"`, bad keys named, exit 2); the
in-process session flies the harness's trajectory to the bit (`tools.ibvs_harness`: the same
`OzawaQuadrotor`, the radio beside it changes nothing); lockstep repeats it bit for bit;
realtime keeps the 1 kHz law; the telemetry is a quadrotor's; a flight that leaves its domain
is recorded and the session runs on; `sitl report --plots` draws the paper's four panels and
a 2-point sweep over a case parameter reaches the flight.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.ozawa_config import load_case, session_case
from firmware_sim.ozawa_outcomes import outcome
from firmware_sim.ozawa_session_probe import OZAWA_TRUTH_COLUMNS, session_log
from protocol.modem_traffic import MCU1_COMPID, VEHICLE_SYSID
from protocol.tlog import TlogReader
from tools.config import load_config
from tools.ibvs_harness import fly
from tools.session import InProcessSession
from tools.sitl_cli import main as sitl_main
from tools.two_process import run_two_process

ROOT = Path(__file__).resolve().parents[2]
CASES = sorted((ROOT / "configs" / "ozawa").glob("case*.toml"))
CASE1 = str(ROOT / "configs" / "ozawa" / "case1.toml")


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def inprocess(out: Path | None, *overrides: str, config: str = CASE1) -> InProcessSession:
    return InProcessSession(load_config(config, list(overrides)), out)


def test_every_case_file_is_a_session_config_and_a_bad_key_is_named(tmp_path, capsys):
    assert len(CASES) == 7
    for path in CASES:
        cfg = load_config(str(path))
        assert cfg.vehicle.kind == "ozawa" and cfg.session.position_source == "down_camera"
        # the harness's case and the session's are one: [ozawa] at [session]'s length, seed
        assert session_case(cfg.ozawa, cfg.session.duration_s, cfg.session.seed) \
            == load_case(path)
    assert load_case(CASES[3]).vision.period_us == 10_000  # case 4
    out = tmp_path / "never"
    for bad, key in (("ozawa.plant.d3=1", "ozawa.plant.d3"), ("ozawa.seed=3", "ozawa.seed"),
                     ("ozawa.vision.period_us=1500", "period_us"),
                     ("session.position_source=stereo", "position_source")):
        rc = sitl_main(["run", "--config", CASE1, "--out", str(out), "--set", bad])
        assert rc == 2 and key in capsys.readouterr().err, bad
    assert not out.exists()


def test_the_inprocess_session_flies_the_harness_trajectory_bit_for_bit(tmp_path, capsys):
    assert sitl_main(["run", "--config", CASE1, "--mode", "inprocess", "--duration", "2",
                      "--out", str(tmp_path)]) == 0
    assert "seed 001 case1: flew to the end" in capsys.readouterr().out
    case = load_case(CASE1, duration_s=2.0)
    log = fly(case)[0].log()
    a = np.loadtxt(tmp_path / "truth.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "truth.csv").read_text().split("\n")[0].split(",") \
        == OZAWA_TRUTH_COLUMNS
    at = np.flatnonzero(np.round(log.t_s * 1e6).astype(int) % 10_000 == 0)  # 100 Hz rows
    assert len(a) == len(at) == 201
    harness = np.column_stack([log.t_s, log.position_m, log.euler_rad, log.tilt_rad, log.ds,
                               log.thrust_n, log.torque_nm])[at]
    assert np.array_equal(a, harness)  # to the bit
    s = json.loads((tmp_path / "summary.json").read_text())
    want = dataclasses.asdict(outcome(log, case))
    assert {k: s["outcome"][k] for k in want} == want  # the harness's measures, exactly
    assert s["flight"] == {"ended": "completed", "ended_at_s": None}
    assert s["sim_time_s"] == 2.0 and s["counters"]["frames_used"] == 61
    # every frame's landmarks, as the harness's camera saw them
    frames = session_log(tmp_path, case.goal)
    assert np.array_equal(frames.frame_uv, log.frame_uv)
    # the report: the outcome table and the paper's four panels
    assert sitl_main(["report", str(tmp_path), "--plots"]) == 0
    out = capsys.readouterr().out
    assert "seed 001 case1" in out and "ozawa_panels.png" in out
    assert (tmp_path / "ozawa_panels.png").stat().st_size > 20_000
    # a killed session (no summary.json): what its logs hold, no crash
    (tmp_path / "summary.json").unlink()
    assert sitl_main(["report", str(tmp_path), "--plots"]) == 0
    assert "INCOMPLETE" in capsys.readouterr().out


def test_telemetry_is_a_quadrotors_and_param_set_changes_the_damping(tmp_path):
    s = inprocess(tmp_path, "session.duration_s=1.5")
    gcs = mavlink2.MAVLink(None, 255, 190)
    frame = bytes(mavlink2.MAVLink_param_set_message(
        VEHICLE_SYSID, MCU1_COMPID, b"IBVS_GAMMA", 0.75, mavlink2.MAV_PARAM_TYPE_REAL32)
        .pack(gcs))
    s.sched.at(1_000_000, s.vehicle.radio_receive, 1_000_000, frame)
    summary = s.run()
    assert s.vehicle.flight.controller.gains.gamma == pytest.approx(0.75)
    assert [e["action"] for e in summary["events"]] == ["param_set"]
    truth = np.loadtxt(tmp_path / "truth.csv", delimiter=",", skiprows=1)
    kinds, heartbeats, values, att = set(), [], [], []
    for _stamp, msg in TlogReader(tmp_path / "modem.tlog"):
        kinds.add(msg.get_type())
        if msg.get_type() == "HEARTBEAT":
            heartbeats.append(msg.type)
        if msg.get_type() == "PARAM_VALUE":
            values.append((msg.param_id, msg.param_value))
        if msg.get_type() == "ATTITUDE":
            att.append((msg.time_boot_ms, msg.roll, msg.pitch, msg.yaw))
    assert set(heartbeats) == {mavlink2.MAV_TYPE_QUADROTOR}
    assert values == [("IBVS_GAMMA", pytest.approx(0.75))]
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "SYS_STATUS"} <= kinds
    # ATTITUDE's roll and pitch come from the on-board gravity direction: with the true IMU
    # they are the plant's (NED: the paper's roll, its pitch and yaw negated)
    for t_ms, roll, pitch, yaw in att[1:]:
        row = truth[np.argmin(np.abs(truth[:, 0] - t_ms / 1000))]
        assert abs(row[0] * 1000 - t_ms) <= 5  # a row within the telemetry tick's ms
        assert roll == pytest.approx(row[4], abs=0.02)
        assert pitch == pytest.approx(-row[5], abs=0.02)
        assert yaw == pytest.approx(-row[6], abs=0.02)


def test_a_flight_that_ends_is_recorded_and_the_session_runs_on(tmp_path):
    """The landmarks outside a bounded image from the start: the flight ends at the first
    frame; the session still runs its 1 s, the radio says why."""
    s = inprocess(tmp_path, "session.duration_s=1", "ozawa.vision.clip_to_image=true",
                  "ozawa.start.position_m=[3.0, 0.0, 0.55]")
    summary = s.run()
    f = summary["flight"]
    assert f["ended"].startswith("landmarks out of the image") and f["ended_at_s"] == 0.0
    assert summary["sim_time_s"] == 1.0 and summary["ended"] == "completed"
    assert [e["cause"] for e in summary["events"]] == ["flight_ended"]
    texts, armed = [], []
    for _stamp, msg in TlogReader(tmp_path / "modem.tlog"):
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        if msg.get_type() == "HEARTBEAT":
            armed.append(bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED))
    assert any("landmarks out of the image" in t for t in texts)
    assert armed and not any(armed)  # disarmed from the end on


def test_lockstep_repeats_inprocess_bit_for_bit_and_realtime_keeps_the_rates(tmp_path):
    args = ["session.duration_s=1.5"]
    a, b, c = tmp_path / "inprocess", tmp_path / "lockstep", tmp_path / "realtime"
    inprocess(a, *args).run()
    s = run_two_process("lockstep", b, CASE1, args, gcs="", timeout_s=120)
    assert s["mode"] == "lockstep" and s["ended"] == "completed"
    for name in ("truth.csv", "image_points.csv", "modem.tlog"):
        assert sha(a / name) == sha(b / name), name
    assert s["groundstation"]["vehicle_heartbeats"] >= 1  # the station heard it
    s = run_two_process("realtime", c, CASE1, args, gcs="", timeout_s=120)
    assert s["mode"] == "realtime" and s["ended"] == "completed"
    assert s["flight"]["ended"] == "completed"
    r = s["rates_hz"]
    assert r["ibvs_law"] == pytest.approx(1000.0, rel=0.02)
    assert r["camera"] == pytest.approx(1e6 / 33_000, rel=0.02)
    assert s["groundstation"]["downlink_messages"].get("HEARTBEAT", 0) >= 1
    assert math.isfinite(s["outcome"]["residual_mm"])


def test_sweep_over_a_case_parameter(tmp_path):
    from tools.sweep import run_sweep
    from tools.sweep_grid import parse_grid

    rec = run_sweep(parse_grid(["ozawa.plant.c1=0.0,4.0"]), 1, 2.0, tmp_path, [], CASE1,
                    progress=False, plot=True)
    rows = rec["rows"]
    assert rec["runs"] == 2 and not any(r["crashed"] for r in rows)
    assert [r["ozawa.plant.c1"] for r in rows] == [0.0, 4.0]
    assert all(r["position_source"] == "down_camera" for r in rows)
    assert rows[0]["final_error_m"] != rows[1]["final_error_m"]  # it reached the flight
    assert all(r["lateral_loop_hz"] == 1000.0 and r["position_fixes_used"] == 61
               for r in rows)
    assert (tmp_path / "runs.csv").exists() and (tmp_path / "sweep.png").exists()


def test_every_gain_parameter_reaches_the_law():
    from firmware_sim.ozawa import OzawaQuadrotor
    from firmware_sim.ozawa_telemetry import gain_params
    from protocol.clock import SimClock
    from protocol.scheduler import Scheduler

    flight = OzawaQuadrotor(load_case(CASE1), Scheduler(SimClock()))
    table = gain_params(flight)
    assert table.as_dict() == {"IBVS_K1": 10.0, "IBVS_K2": 10.0, "IBVS_K3": 10.0,
                               "IBVS_GAMMA": 1.5, "IBVS_KV1": 1.0, "IBVS_KV2": 1.0}
    for name, value in (("IBVS_K2", 7.0), ("IBVS_GAMMA", 0.5), ("IBVS_KV1", 2.0)):
        table.set(name, value)
    g = flight.controller.gains
    assert g.K == (10.0, 7.0, 10.0) and g.gamma == 0.5 and g.K_v == (2.0, 1.0)
