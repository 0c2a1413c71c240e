"""The acceptance of the core: the paper's hover in one process, its session directory, its
determinism, and the `sitl` command line."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools import sitl_cli
from tools.config import load_config
from tools.session import TRUTH_COLUMNS, InProcessSession

REPO = Path(__file__).resolve().parents[2]
CAMERA_HZ = 1 / 0.055
DOCUMENTED_COLUMNS = [
    "t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
    "psi_rad", "theta_rad", "phi_rad", "p_rad_s", "q_rad_s", "r_rad_s",
    "pwm1_us", "pwm2_us", "pwm3_us", "pwm4_us", "pwm5_us", "pwm6_us", "pwm7_us", "pwm8_us",
]


# The core's hover flies on the IDEAL POSITION SENSOR (named so in config and output).
IDEAL = 'session.position_source="ideal"'


def fly(out: Path, *overrides: str) -> dict:
    cfg = load_config(overrides=[IDEAL, "session.seed=7", "session.duration_s=30", *overrides])
    return InProcessSession(cfg, out).run()


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("paper")
    return fly(out), out


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, Path]:
    out = tmp_path_factory.mktemp("cli") / "run"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = sitl_cli.main(["run", "--mode", "inprocess", "--duration", "30", "--seed", "7",
                            "--out", str(out), "--set", IDEAL])
    return rc, buf.getvalue(), out


def read_truth(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


# -- the hover of section VII --------------------------------------------------------------------
def test_paper_hover_holds_the_setpoint(paper) -> None:
    s, _ = paper
    h = s["hover"]
    assert h["rms_xy_m"] <= 0.03
    assert h["rms_z_m"] <= 0.03
    assert h["max_tilt_deg"] <= 5.0
    assert h["settle_time_s"] is not None and h["settle_time_s"] < 30.0
    final_err = np.subtract(h["final_position_m"], [0.0, 1.40, 0.60])
    assert np.linalg.norm(final_err) < 0.05


def test_paper_hover_runs_at_the_paper_rates(paper) -> None:
    r = paper[0]["rates_hz"]
    assert r["physics"] == pytest.approx(1000.0, rel=1e-3)
    assert r["imu"] == pytest.approx(50.0, rel=1e-3)
    assert r["attitude_loop"] == pytest.approx(50.0, rel=1e-3)
    assert r["lateral_loop"] == pytest.approx(CAMERA_HZ, rel=1e-3)
    assert r["position_source"] == pytest.approx(CAMERA_HZ, rel=1e-3)


def test_every_imu_frame_and_fix_arrives_intact(paper) -> None:
    c = paper[0]["counters"]
    assert c["imu_frames"] == 1500  # 50 Hz × 30 s
    assert c["imu_crc_errors"] == 0
    assert c["imu_stale_releases"] == 0  # each 50 Hz release has a fresh sample
    assert c["can_rejected"] == 0
    assert c["position_fixes_too_old"] == 0
    assert c["position_fixes_used"] >= 540


def test_summary_json_has_the_contract_keys(paper) -> None:
    s, out = paper
    j = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert j["mode"] == "inprocess"
    assert j["seed"] == 7
    assert j["sim_time_s"] == 30.0
    assert isinstance(j["wall_time_s"], float) and j["wall_time_s"] > 0
    assert j["real_time_factor"] == pytest.approx(30.0 / j["wall_time_s"])
    assert j["setpoint_m"] == [0.0, 1.40, 0.60]
    assert j["position_source"] == "ideal"
    hover = j["hover"]
    assert set(hover) >= {"settle_time_s", "rms_xy_m", "rms_z_m", "max_tilt_deg",
                          "final_position_m"}
    assert len(hover["final_position_m"]) == 3
    for key in ("rms_xy_m", "rms_z_m", "max_tilt_deg"):
        assert isinstance(hover[key], float) and math.isfinite(hover[key])
    assert set(j["rates_hz"]) >= {"physics", "imu", "attitude_loop", "lateral_loop",
                                  "position_source"}
    # The file is the summary the run returned.
    assert j == json.loads(json.dumps(s))


def test_truth_csv_rows_and_columns(paper) -> None:
    s, out = paper
    header, data = read_truth(out / "truth.csv")
    assert header == DOCUMENTED_COLUMNS == TRUTH_COLUMNS
    assert len(data) >= 50 * 30
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(30.0)
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-9)  # 100 Hz
    pwm = data[:, 13:]
    assert np.all((pwm >= 1000) & (pwm <= 2000))
    assert np.all(pwm == np.round(pwm))
    # The hover figures are those of this log (after the 10 s settle window).
    win = t >= 10.0
    err = data[win, 1:4] - np.array([0.0, 1.40, 0.60])
    assert math.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2)) == pytest.approx(
        s["hover"]["rms_xy_m"], rel=1e-9)
    assert math.sqrt(np.mean(err[:, 2] ** 2)) == pytest.approx(s["hover"]["rms_z_m"], rel=1e-9)
    np.testing.assert_allclose(data[-1, 1:4], s["hover"]["final_position_m"], rtol=1e-12)
    # It starts at the documented airborne offset, 5° of yaw.
    np.testing.assert_allclose(data[0, 1:4], [0.10, 1.30, 0.55], atol=1e-12)
    assert data[0, 7] == pytest.approx(math.radians(5.0))


# -- determinism ---------------------------------------------------------------------------------
def test_same_seed_gives_byte_identical_truth(paper, tmp_path: Path) -> None:
    fly(tmp_path)
    assert (tmp_path / "truth.csv").read_bytes() == (paper[1] / "truth.csv").read_bytes()


def test_different_seed_gives_a_different_flight(paper, tmp_path: Path) -> None:
    fly(tmp_path, "session.seed=8")
    other = (tmp_path / "truth.csv").read_bytes()
    mine = (paper[1] / "truth.csv").read_bytes()
    assert other != mine
    assert other.count(b"\n") == mine.count(b"\n")  # same flight length, other noise
    assert json.loads((tmp_path / "summary.json").read_text())["seed"] == 8


def test_imu_bytes_through_pyserial_give_the_identical_flight(paper, tmp_path: Path) -> None:
    s = fly(tmp_path, 'imu.serial_url="loop://"')
    assert (tmp_path / "truth.csv").read_bytes() == (paper[1] / "truth.csv").read_bytes()
    assert s["counters"]["imu_frames"] == 1500


def test_a_drifting_mcu1_crystal_changes_its_loop_rate(tmp_path: Path) -> None:
    cfg = load_config(overrides=[IDEAL, "session.duration_s=10", "mcu1.clock_drift_ppm=100"])
    r = InProcessSession(cfg, tmp_path).run()["rates_hz"]
    assert (r["attitude_loop"] / 50.0 - 1) * 1e6 == pytest.approx(100.0, abs=5.0)
    assert r["imu"] == pytest.approx(50.0, rel=1e-9)  # the IMU runs on its own clock


# -- the command line ----------------------------------------------------------------------------
def test_cli_run_prints_the_human_summary(cli_run, paper) -> None:
    rc, text, out = cli_run
    assert rc == 0
    assert "session inprocess  seed 7  30.0 s simulated" in text
    assert "IDEAL SENSOR" in text
    rms_mm = paper[0]["hover"]["rms_xy_m"] * 1000
    assert f"rms_xy {rms_mm:.1f} mm" in text
    assert "rates: physics 1000.0 Hz, imu 50.000 Hz, attitude loop 50.000 Hz, " \
           "lateral loop 18.182 Hz" in text
    assert (out / "summary.json").is_file()
    # The CLI flies exactly the flight of the API with the same seed.
    assert (out / "truth.csv").read_bytes() == (paper[1] / "truth.csv").read_bytes()


@pytest.mark.parametrize("args, names", [
    (["--set", "control.zz=1"], "control.zz"),
    (["--set", 'control.a3="x"'], "control.a3"),
    (["--set", "control.a3=x"], "control.a3"),
    (["--set", "imu.rate_hz=-5"], "imu.rate_hz"),
    (["--set", "control.a4=-1"], "control.a4"),
    (["--set", "nosuchsection.key=1"], "nosuchsection"),
    (["--config", "/nonexistent/dir/paper.toml"], "/nonexistent/dir/paper.toml"),
], ids=["unknown-key", "wrong-type", "bare-string", "negative-rate", "unstable-gain",
        "unknown-section", "missing-config"])
def test_cli_bad_config_exits_2_names_the_key_and_writes_nothing(
        args: list[str], names: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = sitl_cli.main(["run", "--duration", "1", "--out", str(out), "--set", IDEAL, *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("sitl: ")
    assert f"'{names}'" in err
    assert not out.exists()


@pytest.mark.parametrize("override, key", [
    ("vehicle.arm_length_m=0", "vehicle.arm_length_m"),
    ("rotors.main_time_constant_s=0", "rotors.main_time_constant_s"),
    ("mcu2.measurement_noise_m=0", "mcu2.measurement_noise_m"),
    ("ideal_sensor.latency_us=-1", "ideal_sensor.latency_us"),
    ("session.settle_tolerance_m=0", "session.settle_tolerance_m"),
    ("vehicle.drag_n_per_m_s=[-0.1, 0.1, 0.15]", "vehicle.drag_n_per_m_s"),
    ("imu.rate_hz=3000000", "imu.rate_hz"),  # a period that rounds to 0 µs
])
def test_cli_out_of_range_value_names_the_offending_key(
        override: str, key: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """README: an out-of-range value exits with status 2 and names *the* key, starting nothing."""
    out = tmp_path / "out"
    try:
        rc = sitl_cli.main(["run", "--duration", "0.1", "--out", str(out), "--set", IDEAL,
                            "--set", override])
    except Exception as e:  # a traceback instead of the documented exit status
        pytest.fail(f"{override}: raised {type(e).__name__}: {e}")
    err = capsys.readouterr().err
    assert rc == 2, f"{override} was accepted"
    assert f"config key '{key}'" in err
    assert not out.exists()


def test_cli_bad_config_file_content_names_the_key(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[imu]\nrate_hz = 50.0\ngyro_range = 300.0\n", encoding="utf-8")
    out = tmp_path / "out"
    assert sitl_cli.main(["run", "--config", str(cfg), "--out", str(out)]) == 2
    assert "'imu.gyro_range'" in capsys.readouterr().err
    assert not out.exists()


def test_cli_as_a_program_exits_2_for_an_unknown_key(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "tools.sitl_cli", "run", "--set", "control.zz=1",
         "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "control.zz" in proc.stderr
    assert "unknown key" in proc.stderr
    assert proc.stdout == ""
    assert not out.exists()


def test_paper_toml_is_the_embedded_default() -> None:
    assert load_config(REPO / "configs" / "paper.toml") == load_config()
