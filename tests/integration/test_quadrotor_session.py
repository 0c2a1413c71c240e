"""Seed 002's quadrotor as a session vehicle: configs/quadrotor.toml in every mode.

The acceptance items of issue 14 that live at session level: the config selects the kind and
refuses a bad key (exit 2); in-process, lockstep and realtime sessions fly it; in-process and
lockstep logs are bit-identical; its MAVLink is the octorotor's where it applies (HEARTBEAT of
MAV_TYPE_QUADROTOR, PARAM_SET on the PID gains); the circle is tracked within 0.3 m RMS with
the EKF — not truth — in the loop.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocol.modem_traffic import MCU1_COMPID, VEHICLE_SYSID
from protocol.tlog import TlogReader
from tools.config import load_config
from tools.session import InProcessSession
from tools.sitl_cli import main as sitl_main
from tools.two_process import run_two_process

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / "configs" / "quadrotor.toml")


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def inprocess(out: Path | None, *overrides: str) -> InProcessSession:
    return InProcessSession(load_config(CONFIG, list(overrides)), out)


def test_the_config_selects_the_quadrotor_and_refuses_a_bad_key(tmp_path, capsys):
    cfg = load_config(CONFIG)
    assert cfg.vehicle.kind == "quadrotor" and cfg.session.position_source == "down_camera"
    assert cfg.quadrotor.target.path == "circle" and cfg.quadrotor.target.radius_m == 5.0
    out = tmp_path / "never"
    rc = sitl_main(["run", "--config", CONFIG, "--out", str(out),
                    "--set", "quadrotor.control.kp_x=1"])
    err = capsys.readouterr().err
    assert rc == 2 and "quadrotor.control.kp_x" in err and "unknown key" in err
    assert not out.exists()
    rc = sitl_main(["run", "--config", CONFIG, "--out", str(out),
                    "--set", "session.position_source=stereo"])
    assert rc == 2 and "position_source" in capsys.readouterr().err
    rc = sitl_main(["run", "--config", CONFIG, "--out", str(out), "--set", "camera.video=on"])
    assert rc == 2 and "camera.video" in capsys.readouterr().err
    rc = sitl_main(["run", "--config", CONFIG, "--out", str(out), "--mode", "lockstep",
                    "--truth", "udpout:127.0.0.1:14999"])
    assert rc == 2 and "--truth" in capsys.readouterr().err
    assert not out.exists()


def _param_set(name: str, value: float) -> bytes:
    gcs = mavlink2.MAVLink(None, 255, 190)
    msg = mavlink2.MAVLink_param_set_message(VEHICLE_SYSID, MCU1_COMPID, name.encode(), value,
                                             mavlink2.MAV_PARAM_TYPE_REAL32)
    return bytes(msg.pack(gcs))


def test_telemetry_is_a_quadrotors_and_param_set_retunes_a_pid(tmp_path):
    s = inprocess(tmp_path, "session.duration_s=2")
    t_set = 1_000_000
    s.sched.at(t_set, s.vehicle.radio_receive, t_set, _param_set("X_KP", 1.5))
    summary = s.run()
    assert s.vehicle.computer.ctrl.x.g.kp == pytest.approx(1.5)
    heartbeats, values, kinds, landed = [], [], set(), []
    for _stamp, msg in TlogReader(tmp_path / "modem.tlog"):
        kinds.add(msg.get_type())
        if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == VEHICLE_SYSID:
            heartbeats.append(msg.type)
        if msg.get_type() == "PARAM_VALUE":
            values.append((msg.param_id, msg.param_value))
        if msg.get_type() == "EXTENDED_SYS_STATE":
            landed.append(msg.landed_state)
    assert heartbeats and set(heartbeats) == {mavlink2.MAV_TYPE_QUADROTOR}
    assert values == [("X_KP", pytest.approx(1.5))]
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "SYS_STATUS"} <= kinds
    assert landed and set(landed) == {mavlink2.MAV_LANDED_STATE_IN_AIR}
    ev = [e for e in summary["events"] if e["action"] == "param_set"]
    assert len(ev) == 1 and ev[0]["time_s"] >= 1.0
    # the rest of the truth: the target's columns, 100 Hz
    header = (tmp_path / "truth.csv").read_text().splitlines()[0].split(",")
    assert {"target_north_m", "target_east_m", "target_heading_rad"} <= set(header)


def test_circle_tracking_with_the_ekf_in_the_loop_is_within_0_3_m():
    """Issue 14: a 1 m/s target on a 5 m circle, RMS horizontal error ≤ 0.3 m after
    convergence, the EKF (not truth) flying the loops; its NEES in the χ²₉ range."""
    summary = inprocess(None, "session.duration_s=12").run()
    assert summary["estimator"] == "ekf"
    tr = summary["tracking"]
    assert tr["samples"] >= 690  # 7 s at 100 Hz after the 5 s of convergence
    assert tr["rms_horizontal_m"] <= 0.3
    assert tr["max_horizontal_m_after"] <= 0.5
    assert 3.0 <= summary["ekf"]["anees"] <= 20.0
    assert summary["counters"]["target_not_in_view"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("path", ["straight", "step_turn"])
def test_straight_and_step_turn_tracking_within_0_3_m(path):
    summary = inprocess(None, "session.duration_s=20", f"quadrotor.target.path={path}").run()
    assert summary["tracking"]["rms_horizontal_m"] <= 0.3


def test_lockstep_logs_are_bit_identical_to_inprocess(tmp_path):
    args = ["session.seed=11", "session.duration_s=2"]
    a, b = tmp_path / "inprocess", tmp_path / "lockstep"
    InProcessSession(load_config(CONFIG, args), a).run()
    s = run_two_process("lockstep", b, CONFIG, args, gcs="", timeout_s=120)
    assert s["mode"] == "lockstep" and s["ended"] == "completed"
    for name in ("truth.csv", "ekf.csv", "modem.tlog"):
        assert sha(a / name) == sha(b / name), name
    assert s["groundstation"]["vehicle_heartbeats"] >= 2  # the station heard it


def test_realtime_session_keeps_the_rates(tmp_path):
    s = run_two_process("realtime", tmp_path, CONFIG, ["session.duration_s=2"], gcs="",
                        timeout_s=120)
    assert s["mode"] == "realtime" and s["ended"] == "completed"
    r = s["rates_hz"]
    assert r["control_loop"] == pytest.approx(200.0, rel=0.02)
    assert r["camera"] == pytest.approx(20.0, rel=0.02)
    assert s["groundstation"]["downlink_messages"].get("HEARTBEAT", 0) >= 1
    assert math.isfinite(s["tracking"]["max_horizontal_m"])


def test_report_plots_tracking_and_ekf_states(tmp_path, capsys):
    inprocess(tmp_path, "session.duration_s=3", "quadrotor.converged_after_s=1").run()
    assert sitl_main(["report", str(tmp_path), "--plots"]) == 0
    text = capsys.readouterr().out
    assert "rms horiz. cm" in text and "ANEES" in text
    assert "camera exposure → motor commands (on board)" in text
    for name in ("tracking.png", "ekf_states.png", "latency_decomposition.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    import numpy as np

    from tools.logs import load_csv

    d = load_csv(tmp_path / "ekf.csv")
    assert len(d) == 301  # 100 Hz, t = 0 … 3 s
    # the bands the plot draws are the filter's own: σ > 0, and the truth mostly within 3σ
    inside = np.abs(d["px_m_hat"] - d["px_m_true"]) <= 3 * d["px_m_sigma"]
    assert (d["px_m_sigma"] > 0).all() and inside.mean() >= 0.9
    # a killed session (no summary.json): what its logs hold, and its plots
    (tmp_path / "summary.json").unlink()
    (tmp_path / "tracking.png").unlink()
    assert sitl_main(["report", str(tmp_path), "--plots"]) == 0
    assert "INCOMPLETE" in capsys.readouterr().out
    assert (tmp_path / "tracking.png").exists()


def test_sweep_over_a_quadrotor_parameter(tmp_path):
    from tools.sweep import run_sweep
    from tools.sweep_grid import parse_grid

    rec = run_sweep(parse_grid(["quadrotor.target.speed_m_s=0.5,1.0"]), 1, 4.0, tmp_path,
                    ["quadrotor.converged_after_s=2"], CONFIG, progress=False, plot=True)
    rows = rec["rows"]
    assert rec["runs"] == 2 and not any(r["crashed"] for r in rows)
    assert [r["quadrotor.target.speed_m_s"] for r in rows] == [0.5, 1.0]
    assert all(r["position_source"] == "down_camera" and r["rms_xy_m"] <= 0.3 for r in rows)
    assert rows[0]["rms_xy_m"] != rows[1]["rms_xy_m"]  # the parameter reached the flight
    assert rows[0]["e2e_latency_p50_ms"] == pytest.approx(5.0)  # on-board processing
    assert (tmp_path / "runs.csv").exists() and (tmp_path / "sweep.png").exists()


def test_the_session_flies_the_harness_loop_exactly_with_truth_in_the_loop(tmp_path):
    """The composition — parts at their own rates on the scheduler, the on-board computer's
    period after the sensors at each instant — against the library's plain loop written
    apart (tools/quadrotor_harness.py): with the true state in the loops (no estimator, so no
    random stream enters the control) the trajectories agree to the bit."""
    import numpy as np

    from firmware_sim.vehicle.ground_robot import circle
    from tools.logs import load_csv
    from tools.quadrotor_harness import HarnessConfig, run

    log = run(HarnessConfig(estimator="truth"), 2.0, 1, robot=circle(1.0, 5.0))
    inprocess(tmp_path, "session.duration_s=2", "quadrotor.ekf.estimator=truth",
              "quadrotor.vision_processing_us=0", "session.truth_rate_hz=200").run()
    t = load_csv(tmp_path / "truth.csv")
    pos = np.stack([t["north_m"], t["east_m"], t["down_m"]], axis=1)
    assert len(pos) == len(log.position_ned) == 401
    assert np.allclose(t["t_s"], log.t_s, rtol=0, atol=1e-12)  # (µs / 1e6 vs k·dt·1e-6)
    assert np.array_equal(pos, log.position_ned)
    assert np.array_equal(np.stack([t["phi_rad"], t["theta_rad"], t["psi_rad"]], axis=1),
                          log.euler)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_gcs_on_the_station_sees_a_quadrotor_and_tunes_its_pid(tmp_path, mode):
    """pymavlink's mavutil as a GCS on the ground station's router port: the vehicle's
    HEARTBEAT is a quadrotor's, its 18 PID gains are listed, a PARAM_SET is echoed and is an
    event of the session (in lockstep it rides up with the vehicle's next TICK)."""
    import socket
    import threading
    import time

    from pymavlink import mavutil

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250,
                                     source_component=190)
    result: dict = {}
    dur = "30" if mode == "lockstep" else "12"
    th = threading.Thread(target=lambda: result.update(summary=run_two_process(
        mode, tmp_path, CONFIG, [f"session.duration_s={dur}"],
        gcs=f"udpout:127.0.0.1:{port}", timeout_s=120)), daemon=True)
    th.start()

    def recv(kind: str, cond=lambda m: True, timeout_s: float = 20.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = gcs.recv_match(type=kind, blocking=True, timeout=0.5)
            if m is not None and cond(m):
                return m
        return None

    try:
        hb = recv("HEARTBEAT", lambda m: m.get_srcSystem() == VEHICLE_SYSID)
        assert hb is not None and hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
        gcs.mav.param_request_list_send(VEHICLE_SYSID, MCU1_COMPID)
        first = recv("PARAM_VALUE")
        assert first is not None and first.param_count == 18
        gcs.mav.param_set_send(VEHICLE_SYSID, MCU1_COMPID, b"Y_KD", 2.0,
                               mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        echo = recv("PARAM_VALUE", lambda m: m.param_id == "Y_KD" and m.param_value == 2.0)
        assert echo is not None
    finally:
        th.join(timeout=150)
        gcs.close()
    s = result["summary"]
    ev = [e for e in s["events"] if e["action"] == "param_set"]
    assert ev and ev[0]["detail"]["Y_KD"] == pytest.approx(2.0)
    assert s["tracking"]["rms_horizontal_m"] <= 0.3


def test_circle_tracking_on_rendered_images_is_within_0_3_m():
    """`quadrotor.camera_images = true`: each frame rendered and measured with OpenCV on
    board (firmware_sim/quadrotor/image_camera.py) — the same bound, EKF in the loop."""
    summary = inprocess(None, "session.duration_s=10", "quadrotor.camera_images=true").run()
    assert summary["tracking"]["rms_horizontal_m"] <= 0.3
    assert summary["ekf"]["updates"]["pixels"] == summary["counters"]["camera_frames"] - 1
    assert summary["counters"]["target_not_in_view"] == 0
