"""The vehicle's composition (`firmware_sim.kinds`, `firmware_sim.octorotor`): the kind the
config names is the one built, its parts and task table are the ones the config declares, and
the session probe only observes (a flight with it and one without it are the same, bit for
bit)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.config import CameraParams, IdealSensorParams, Mcu1Params
from firmware_sim.kinds import KINDS, vehicle_kind
from firmware_sim.octorotor import Octorotor
from firmware_sim.parts import Computer, Part, Plant
from firmware_sim.session_probe import SessionProbe
from firmware_sim.vehicle.params import VehicleParams
from firmware_sim.vehicle_config import (
    ScenarioParams,
    SessionParams,
    VehicleConfig,
    load_vehicle_config,
)
from firmware_sim.vehicle_sim import build_vehicle
from protocol.clock import SimClock
from protocol.config import ConfigError
from protocol.scheduler import Scheduler

IDEAL = SessionParams(position_source="ideal")


def _build(cfg: VehicleConfig, out_dir: Path | None = None, truth_sink=None) -> Octorotor:
    return build_vehicle(cfg, Scheduler(SimClock()), out_dir, truth_sink=truth_sink)


def _rows(v: Octorotor) -> dict[str, tuple[int | None, int, str]]:
    return {s.name: (s.period_us, s.phase_us, s.computer) for s in v.task_table()}


# -- kinds ------------------------------------------------------------------------------------
def test_an_unknown_kind_is_refused_naming_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"vehicle\.kind must be one of \['landing', "
                                         r"'octorotor', 'ozawa', 'quadrotor'\], not "
                                         r"'hexarotor'"):
        vehicle_kind("hexarotor")
    assert vehicle_kind("octorotor") is Octorotor
    # seeds 002 and 001; seed 003's landing: firmware_sim/landing_session
    assert sorted(KINDS) == ["landing", "octorotor", "ozawa", "quadrotor"]
    with pytest.raises(ValueError, match="kind must be one of"):
        VehicleParams(kind="hexarotor")


def test_an_unknown_kind_in_the_config_names_its_key() -> None:
    with pytest.raises(ConfigError) as err:
        load_vehicle_config(table={"vehicle": {"kind": "hexarotor"}})
    assert "vehicle.kind" in str(err.value) and "octorotor" in str(err.value)


# -- parts and task table -------------------------------------------------------------------
def test_the_ideal_source_vehicle_has_its_parts_and_no_camera_rows() -> None:
    v = _build(VehicleConfig(session=IDEAL))
    try:
        assert v.kind == "octorotor"
        assert [type(p).__name__ for p in v.parts] == [
            "ImuSensor", "Mcu1Computer", "IdealPositionSource", "Mcu2Computer", "SessionProbe"]
        assert v.cameras is None and v.rig is None and v.pilot is None
        assert all(isinstance(p, Part) for p in v.parts)
        assert isinstance(v.mcu1_computer, Computer) and isinstance(v.mcu2_computer, Computer)
        assert isinstance(v.plant, Plant)
        rows = _rows(v)
        assert list(rows) == ["physics", "imu", "attitude_loop", "position_source",
                              "lateral_loop", "telemetry", "failsafe_watchdog", "truth_log",
                              "log_flush"]
        assert "camera" not in rows and "truth_port" not in rows
        assert rows["physics"][0] == 1000 and rows["attitude_loop"][0] == 20_000
        assert rows["attitude_loop"][1:] == (3000, "mcu1")
        assert rows["position_source"] == (55_000, 0, "ideal_sensor")
        assert rows["lateral_loop"][0] is None  # released by each fix
        assert rows["truth_log"][0] == 10_000  # 100 Hz
        assert sorted(v.links) == ["can_mcu1_to_mcu2", "can_mcu2_to_mcu1", "imu_serial",
                                   "modem_down", "modem_up", "position_source"]
        assert "video" not in v.links
    finally:
        v.close()


def test_the_task_table_follows_the_config() -> None:
    cfg = VehicleConfig(session=dataclasses.replace(IDEAL, physics_rate_hz=2000.0,
                                                    truth_rate_hz=50.0),
                        mcu1=Mcu1Params(loop_rate_hz=100.0, loop_phase_us=1500),
                        ideal_sensor=IdealSensorParams(period_us=40_000, phase_us=7000),
                        scenario=ScenarioParams(altitude="manual"))
    v = _build(cfg, truth_sink=lambda b: None)
    try:
        rows = _rows(v)
        assert rows["physics"][0] == 500
        assert rows["attitude_loop"][:2] == (10_000, 1500)
        assert rows["position_source"][:2] == (40_000, 7000)
        assert rows["truth_log"][0] == 20_000
        assert "pilot" in rows and v.pilot is not None  # the pilot flies the altitude
        assert rows["truth_port"][0] == 20_000  # only with a truth sink
        assert [type(p).__name__ for p in v.parts][:2] == ["ImuSensor", "Pilot"]
    finally:
        v.close()


def test_camera_rows_only_with_cameras() -> None:
    v = _build(VehicleConfig(session=IDEAL, camera=CameraParams(video="on",
                                                                period_us=50_000)))
    try:
        rows = _rows(v)
        assert rows["camera"][:1] == (50_000,) and rows["position_source"][0] == 55_000
        assert v.rig is not None and len(v.rig.cameras) == 2  # the paper's stereo pair
        assert "video" in v.links
    finally:
        v.close()
    stereo = _build(VehicleConfig())
    try:
        rows = _rows(stereo)
        assert "camera" in rows and "position_source" not in rows and stereo.ideal is None
    finally:
        stereo.close()


# -- the probe only observes ------------------------------------------------------------------
def _fly(cfg: VehicleConfig, out_dir: Path | None, truth: list | None, t_us: int) -> dict:
    v = _build(cfg, out_dir, truth.append if truth is not None else None)
    try:
        v.sched.run_until(t_us)
        p = v.plant
        return {"t": p.t_us, "pos": np.array(p.pos).tolist(), "vel": np.array(p.vel).tolist(),
                "q": np.array(p.q).tolist(), "rates": np.array(p.rates).tolist(),
                "pwm": list(p.pwm), "mcu1_pwm": list(v.mcu1.last_pwm),
                "mcu2_u": v.mcu2.u, "fixes": v.mcu2.used_fixes}
    finally:
        v.close()


def test_the_session_probe_only_observes(tmp_path: Path, monkeypatch) -> None:
    cfg = VehicleConfig(session=IDEAL)
    truth: list[bytes] = []
    with_probe = _fly(cfg, tmp_path, truth, 2_000_000)
    assert truth and (tmp_path / "truth.csv").stat().st_size > 0  # it did observe
    assert with_probe["fixes"] > 30
    # The same flight with the probe blind and deaf: no tasks, every hook a no-op, no logs.
    monkeypatch.setattr(SessionProbe, "task_table", lambda self: [])
    for hook in ("on_imu_sample", "on_attitude_estimate", "on_exposure", "on_frame_arrival",
                 "on_fix_received", "on_fix_used", "on_loop_done"):
        monkeypatch.setattr(SessionProbe, hook, lambda self, *a, **k: None)
    without = _fly(cfg, None, None, 2_000_000)
    assert without == with_probe


@pytest.mark.parametrize("config", ["quadrotor.toml", "ozawa/case1.toml", "landing.toml"])
def test_a_kind_without_a_truth_port_refuses_a_truth_sink_before_building(config):
    """Only the octorotor serves HIL_STATE_QUATERNION of the paper frame: another kind asked
    for it is refused once, in `build_vehicle`, naming the flag and the kind."""
    root = Path(__file__).resolve().parents[2]
    cfg = load_vehicle_config(root / "configs" / config)
    assert vehicle_kind(cfg.vehicle.kind).truth_port is False
    with pytest.raises(ValueError, match=rf"--truth: a {cfg.vehicle.kind} has no simulator"):
        _build(cfg, truth_sink=lambda b: None)
