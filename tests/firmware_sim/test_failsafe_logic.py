"""The failsafes' pieces on their own: IMU plausibility and staleness, the vision state
machine, the modem-link monitor, scheduled link outages, the CAN failsafe frames, and the
[failsafe] / [faults] configuration (a bad value names its key and `sitl run` exits 2)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_sim import can_frames
from firmware_sim.events import EventLog
from firmware_sim.mcu1.imu_failsafe import ImuFailsafe, plausible
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.mcu2.vision_failsafe import DESCEND, HOLD, SERVOING, VisionFailsafe
from protocol.config import ConfigError
from protocol.link import Link, LinkConfig
from protocol.records import FailsafeCommand, ImuSample
from tools.config import load_config

ROOT = Path(__file__).resolve().parents[2]
DEG = math.pi / 180
G = 9.80665
LIM = (2000 * DEG, 16 * G)


def sample(gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, G), mag=(0.25, 0.0, -0.4)) -> ImuSample:
    return ImuSample(0, gyro, accel, mag)


def test_plausibility_refuses_nan_and_values_beyond_the_limits():
    assert plausible(sample(), *LIM)
    assert plausible(sample(gyro=(1999 * DEG, 0, 0), accel=(0, 0, 15.9 * G)), *LIM)
    assert not plausible(sample(gyro=(2001 * DEG, 0, 0)), *LIM)
    assert not plausible(sample(accel=(0, -16.1 * G, 0)), *LIM)
    assert not plausible(sample(gyro=(math.nan, 0, 0)), *LIM)
    assert not plausible(sample(accel=(0, 0, math.inf)), *LIM)
    assert not plausible(sample(mag=(math.nan, 0, 0)), *LIM)


def test_imu_failsafe_counts_releases_without_a_valid_frame():
    fs = ImuFailsafe(5, 2000, 16)
    t = 0
    for _ in range(10):  # a healthy IMU: a valid frame before every release
        t += 20_000
        assert fs.accept(t - 17_000, sample())
        assert fs.check(t) is None
    for _ in range(4):
        t += 20_000
        assert fs.check(t) is None
    t += 20_000
    assert fs.check(t) == "imu_stale"  # the 5th release without a frame
    assert fs.age_s(t) == pytest.approx(0.117)
    assert fs.check(t + 20_000) is None  # latched: reported once


def test_imu_failsafe_names_implausible_frames():
    fs = ImuFailsafe(3, 2000, 16)
    fs.accept(0, sample())
    fs.check(3000)
    for k in range(1, 4):
        assert not fs.accept(k * 20_000, sample(gyro=(3000 * DEG, 0, 0)))
        cause = fs.check(k * 20_000 + 3000)
    assert cause == "imu_implausible" and fs.implausible == 3


def test_vision_failsafe_hold_recover_descend():
    fs = VisionFailsafe(500_000, 5_000_000)
    assert fs.check(0) is None  # starts the clock
    fs.on_fix(100_000)
    assert fs.check(590_000) is None
    assert fs.check(600_000) == "stale" and fs.state == HOLD and not fs.lateral_servo
    assert fs.on_fix(700_000) == "recovered" and fs.state == SERVOING
    assert fs.check(1_200_000) == "stale"
    assert fs.check(5_700_000) == "descend" and fs.state == DESCEND
    assert fs.on_fix(6_000_000) == "resumed_landing" and fs.state == DESCEND
    assert fs.check(6_500_000) == "stale"  # lateral off again, still landing
    assert VisionFailsafe(1, 2, enabled=False).check(10**9) is None


def test_link_monitor_lost_and_restored():
    m = LinkMonitor(1_500_000)
    assert m.check(10_000_000) is None  # never heard from: nothing to lose
    m.on_message(1_000_000)
    assert m.check(2_490_000) is None
    assert m.check(2_500_000) == pytest.approx(1.5)
    assert m.check(2_600_000) is None  # reported once
    assert m.on_message(3_000_000) == pytest.approx(2.0) and not m.lost
    assert m.outages == 1


def test_scheduled_outage_loses_only_inside_its_window_and_draws_no_random_numbers():
    cfg = dict(baud=57600, propagation_us=5000, loss="bernoulli", loss_probability=0.1)
    quiet = Link("modem_up", LinkConfig(**cfg), seed=3)  # sent nothing during the window
    out = Link("modem_up", LinkConfig(**cfg, outages_s=((1.0, 2.0),)), seed=3)
    for k in range(300):
        t = k * 10_000
        b = out.send(t, 44)
        if 1_000_000 <= t < 2_000_000:
            assert b == []
        else:
            assert quiet.send(t, 44) == b
    assert out.stats.outage_lost == 100


def test_can_failsafe_frames_round_trip():
    for action in ("land", "disarm"):
        rec = can_frames.decode(can_frames.failsafe_frame(action), 5)
        assert rec == FailsafeCommand(5, action)


def test_event_log_stamps_session_time():
    now = [1_234_000]
    log = EventLog(lambda: now[0])
    log.sink("mcu2")("vision_stale", "hold", 0.5)
    assert log.to_json() == [{"time_s": 1.234, "source": "mcu2", "cause": "vision_stale",
                              "action": "hold", "detection_latency_s": 0.5}]


@pytest.mark.parametrize("override,key", [
    ("failsafe.vision_stale_s=-1", "failsafe.vision_stale_s"),
    ("failsafe.vision_descend_s=0.2", "failsafe.vision_descend_s"),
    ("failsafe.gyro_limit_dps=0", "failsafe.gyro_limit_dps"),
    ("failsafe.nope=1", "failsafe.nope"),
    ("faults.camera_blackout_s=[[3.0, 1.0]]", "faults.camera_blackout_s"),
    ("modem.outages_s=[[-1.0, 1.0]]", "modem.outages_s"),
])
def test_bad_failsafe_config_names_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=[override])
    assert e.value.key == key


def test_sitl_run_exits_2_on_a_bad_failsafe_value(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "inprocess",
                        "--out", str(tmp_path / "x"), "--set", "failsafe.imu_stale_s=0"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "failsafe.imu_stale_s" in r.stderr
