"""A realtime session on `WallClock` keeps its rates, and every session mode writes a complete
timing.json.

The realtime two-process session (vehicle + ground station over UDP/TCP, 20 s) must run the
physics, the IMU, MCU1's attitude loop and the cameras at their nominal rates (within 0.1 %,
as timing.json reports them) with bounded release errors. The bounds are those a loaded 2-core
CI machine keeps (the figures on a quiet one are benchmarks/bench_timing.py's). The stereo
render runs in the camera process (firmware_sim/render_worker.py), the physics step on demand,
so the vehicle's thread holds only the MCU tasks. The measured figures are printed
(`pytest -s`).
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.timing.child_procs import child_proc
from tools.config import load_config
from tools.session import InProcessSession
from tools.two_process import run_two_process

REALTIME_S = 20
TASKS = {"physics": 1_000, "imu": 20_000, "attitude_loop": 20_000, "camera": 55_000}
ALL_TASKS = {"physics", "imu", "attitude_loop", "camera", "lateral_loop", "telemetry"}
LINKS = {"imu_serial", "can_mcu1_to_mcu2", "can_mcu2_to_mcu1", "video", "modem_up",
         "modem_down"}
STAGES = {"capture_usb", "vision_processing", "modem", "wait_for_lateral_loop",
          "loop_execution"}
TASK_KEYS = {"kind", "computer", "nominal_period_us", "releases", "achieved_rate_hz",
             "rate_error_ppm", "release_error_us", "execution_us", "budget_us", "overruns",
             "missed"}
LINK_KEYS = {"messages", "bytes", "delivered", "lost", "duplicates", "latency_ms"}
TOP_KEYS = {"schema", "mode", "clock", "sim_time_s", "tasks", "links", "end_to_end_ms",
            "computers"}
DIST = {"n", "mean", "p50", "p99", "max"}


@pytest.fixture(scope="module")
def realtime(tmp_path_factory) -> tuple[dict, dict, Path]:
    out = tmp_path_factory.mktemp("realtime")
    summary = run_two_process("realtime", out, None,
                              ["session.seed=7", f"session.duration_s={REALTIME_S}"], gcs="")
    return summary, json.loads((out / "timing.json").read_text()), out


def slope_rate_hz(release_error_us: np.ndarray, period_us: int) -> float:
    """The release rate rebuilt from the raw samples: on `WallClock` start_k = deadline_k +
    lateness_k with deadline_k = deadline_0 + k·period (absolute deadlines, no release
    skipped); 1 / the least-squares slope of start against k."""
    k = np.arange(len(release_error_us), dtype=float)
    return 1e6 / np.polyfit(k, k * period_us + release_error_us, 1)[0]


def steady_from(release_error_us: np.ndarray) -> int:
    """Index of the first release less than 20 ms late: the end of the catch-up after a late
    start (see `test_a_late_ground_station_does_not_delay_the_first_releases`)."""
    on_time = np.nonzero(release_error_us < 20_000)[0]
    return int(on_time[0]) if len(on_time) else len(release_error_us)


def test_realtime_rates_are_nominal_within_0_1_percent(realtime) -> None:
    summary, timing, out = realtime
    samples = np.load(out / "timing_samples.npz")
    print(f"\nrealtime {REALTIME_S} s, real-time factor {summary['real_time_factor']:.4f}:")
    for name, period in TASKS.items():
        t = timing["tasks"][name]
        nominal = 1e6 / period
        err = samples[f"release_error_us/{name}"]
        i0 = steady_from(err)
        steady = slope_rate_hz(err[i0:], period)
        print(f"  {name:14s} releases {t['releases']:6d}  rate {t['achieved_rate_hz']:10.5f} Hz"
              f"  ({t['rate_error_ppm']:+7.1f} ppm); first release {err[0] / 1e3:.1f} ms late, "
              f"after it {steady:.5f} Hz ({(steady / nominal - 1) * 1e6:+.1f} ppm)")
        assert t["nominal_period_us"] == period
        if t["kind"] == "on_demand":
            # The physics step on a wall clock: every step, run just before the event that
            # observes it; its release error is the catch-up lag, bounded by the gaps
            # between events (≤ 20 ms) plus the host's delays.
            assert name == "physics" and t["rate_error_ppm"] == 0.0
            assert abs(t["releases"] - REALTIME_S * 1e6 / period) <= 2
            assert np.percentile(err, 50) < 20_000
            continue
        assert i0 < 0.05 * len(err), name  # the catch-up is over within the first 5 %
        assert steady == pytest.approx(nominal, rel=1e-3), name
        # The report's figure is the one the release records give.
        assert t["achieved_rate_hz"] == pytest.approx(slope_rate_hz(err, period),
                                                      rel=1e-6), name
        # No release was skipped: the whole session's deadlines, less the process start-up
        # before the first one.
        assert t["releases"] >= (REALTIME_S - 0.5) * nominal, name
        assert t["releases"] <= REALTIME_S * nominal + 1, name


def test_realtime_release_errors_are_bounded(realtime) -> None:
    _, timing, out = realtime
    samples = np.load(out / "timing_samples.npz")
    cam_exec = timing["tasks"]["camera"]["execution_us"]
    print(f"\nrelease error on WallClock after the start (camera task, the exposure "
          f"snapshot: mean {cam_exec['mean'] / 1e3:.3f} ms, max {cam_exec['max'] / 1e3:.3f} ms "
          f"of host time in the vehicle's thread; the render is in the camera process):")
    for name in TASKS:
        t = timing["tasks"][name]
        err = samples[f"release_error_us/{name}"]
        assert len(err) == t["releases"]
        e = err[steady_from(err):]
        p50, p99 = np.percentile(e, [50, 99])
        print(f"  {name:14s} p50 {p50 / 1e3:7.3f} ms  p99 {p99 / 1e3:7.3f} ms  "
              f"max {e.max() / 1e3:7.3f} ms  >1 ms late {np.mean(e > 1_000):6.1%}  "
              f"missed {t['missed']}  overruns {t['overruns']} (whole session: p99 "
              f"{t['release_error_us']['p99'] / 1e3:.3f} ms, max "
              f"{t['release_error_us']['max'] / 1e3:.3f} ms)")
        # Bounds a 2-core CI host loaded 2–3× over still keeps; idle, the MCU tasks' p50 is
        # a few µs (the physics catch-up lag a few ms: it runs just before each event).
        assert p50 < 20_000, name
        # Nothing waits for long: the vehicle's thread holds no long task.
        assert p99 < cam_exec["max"] + 50_000, name
        assert e.max() < 1_000_000, name  # no stall of a second
        # Deadlines are absolute: a late release is followed by on-time ones, the lateness
        # never accumulates over the session.
        assert np.median(e[-len(e) // 10:]) < 20_000, name


def _udp_bound(port: int) -> bool:
    rows = Path("/proc/net/udp").read_text().splitlines()[1:]
    return any(r.split()[1].endswith(f":{port:04X}") for r in rows)


def test_realtime_flight_starts_at_session_time_zero(realtime) -> None:
    _, timing, out = realtime
    first_row = float((out / "truth.csv").read_text().splitlines()[1].split(",")[0])
    print(f"\nrealtime: truth.csv starts at {first_row:.3f} s; physics "
          f"{timing['tasks']['physics']['releases']} releases of {REALTIME_S * 1000}")
    assert timing["tasks"]["physics"]["releases"] == REALTIME_S * 1000
    assert timing["tasks"]["imu"]["releases"] == REALTIME_S * 50 + 1
    assert first_row == 0.0


def test_a_late_ground_station_does_not_delay_the_first_releases(tmp_path) -> None:
    """The ground station is held (SIGSTOP) until the vehicle's clock has been made, then 1 s
    more: the flight must still start on time in the vehicle's own session time."""
    out = tmp_path / "late_station"
    seen: dict = {}

    def hold_station() -> None:
        end = time.monotonic() + 60
        try:
            while (gs := child_proc("groundstation.cli", out)) is None:
                assert time.monotonic() < end
                time.sleep(0.002)
            os.kill(int(gs.name), signal.SIGSTOP)
            try:
                while (veh := child_proc("firmware_sim.cli", out)) is None:
                    assert time.monotonic() < end
                    time.sleep(0.01)
                cmd = (veh / "cmdline").read_bytes().split(b"\0")
                radio = int(cmd[cmd.index(b"--radio") + 1].rsplit(b":", 1)[1])
                while not _udp_bound(radio):  # bound right after the WallClock is made
                    assert time.monotonic() < end
                    time.sleep(0.01)
                time.sleep(1.0)
                seen["held"] = True
            finally:
                os.kill(int(gs.name), signal.SIGCONT)
        except BaseException as e:
            seen["error"] = repr(e)

    th = threading.Thread(target=hold_station, daemon=True)
    th.start()
    run_two_process("realtime", out, None, ["session.seed=7", "session.duration_s=4"], gcs="")
    th.join(10)
    assert seen.get("held") and "error" not in seen, seen
    timing = json.loads((out / "timing.json").read_text())
    samples = np.load(out / "timing_samples.npz")
    first = {n: int(samples[f"release_error_us/{n}"][0]) for n in TASKS}
    first_row = float((out / "truth.csv").read_text().splitlines()[1].split(",")[0])
    print(f"\nstation held 1 s after the vehicle's clock started: first releases late by "
          f"{ {n: f'{v / 1e3:.1f} ms' for n, v in first.items()} }, rates "
          f"{ {n: round(timing['tasks'][n]['rate_error_ppm']) for n in TASKS} } ppm, "
          f"truth.csv starts at {first_row:.3f} s")
    # Session time starts when the station has connected (before the fix: 1.7 s late first
    # releases, a catch-up burst, rates +82 %, truth.csv from 1.73 s).
    assert max(first.values()) < 50_000
    assert first_row < 0.2
    # No catch-up burst in the rates either (0.5 %: a 4 s session is short for 0.1 %).
    for name, period in TASKS.items():
        assert timing["tasks"][name]["achieved_rate_hz"] == pytest.approx(1e6 / period,
                                                                          rel=5e-3), name


# -- timing.json is complete in every mode --------------------------------------------------
@pytest.fixture(scope="module")
def inprocess(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("inprocess")
    InProcessSession(load_config(overrides=["session.duration_s=2"]), out).run()
    assert (out / "timing_samples.npz").exists()
    return json.loads((out / "timing.json").read_text())


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("lockstep")
    run_two_process("lockstep", out, None, ["session.duration_s=2"], gcs="")
    assert (out / "timing_samples.npz").exists()
    return json.loads((out / "timing.json").read_text())


def check_complete(timing: dict, mode: str, clock: str, duration_s: float,
                   extra_tasks: set[str]) -> None:
    assert set(timing) >= TOP_KEYS
    assert timing["schema"] == 1 and timing["mode"] == mode and timing["clock"] == clock
    # The plant's time: the session flown (on WallClock too, not the clock when the report is
    # built, a little after the end).
    assert timing["sim_time_s"] == duration_s
    assert set(timing["tasks"]) >= ALL_TASKS | extra_tasks
    for name, t in timing["tasks"].items():
        assert set(t) >= TASK_KEYS, name
        assert set(t["release_error_us"]) == {"mean", "p50", "p99", "max"}, name
        assert set(t["execution_us"]) == {"mean", "p99", "max"}, name
        assert t["kind"] in ("periodic", "triggered", "on_demand") and t["computer"] != "?", name
        assert t["releases"] > 0 and t["achieved_rate_hz"] > 0, name
        assert t["rate_error_ppm"] is not None, name
        assert all(v is not None for v in t["release_error_us"].values()), name
        if clock == "sim":
            assert t["release_error_us"]["max"] == 0, name  # exact by construction
    assert timing["tasks"]["lateral_loop"]["kind"] == "triggered"
    assert set(timing["links"]) >= LINKS
    for name, lk in timing["links"].items():
        assert set(lk) >= LINK_KEYS, name
        assert set(lk["latency_ms"]) == {"mean", "p50", "p99", "max"}, name
        assert lk["messages"] > 0 and lk["delivered"] > 0, name
        assert lk["delivered"] + lk["lost"] == lk["messages"], name
        assert all(v is not None for v in lk["latency_ms"].values()), name
    e2e = timing["end_to_end_ms"]
    assert set(e2e) == {"total", "stages"} and set(e2e["stages"]) == STAGES
    assert set(e2e["total"]) == DIST and e2e["total"]["n"] > 0
    for name, st in e2e["stages"].items():
        assert set(st) == DIST and st["n"] == e2e["total"]["n"], name
    assert e2e["total"]["mean"] == pytest.approx(
        sum(s["mean"] for s in e2e["stages"].values()), rel=1e-9)
    for name in ("mcu1", "mcu2"):
        c = timing["computers"][name]
        assert set(c) >= {"configured_offset_us", "configured_drift_ppm", "measured_drift_ppm",
                          "measured_from"}
        assert c["measured_drift_ppm"] is not None, name
    if mode != "inprocess":
        ground = timing["computers"]["ground_pc"]
        assert ground["clock"] == ("host monotonic" if mode == "realtime"
                                   else "session (lockstep)")
        assert "timesync" in ground
        if mode == "realtime":
            assert ground["timesync"]["samples"] > 0
            assert {"offset_us_median", "offset_us_spread", "rtt_us_median"} <= set(
                ground["timesync"])
            assert {"true_offset_us", "timesync_error_us"} <= set(ground)


def test_timing_json_is_complete_inprocess(inprocess) -> None:
    check_complete(inprocess, "inprocess", "sim", 2.0, {"vision"})


def test_timing_json_is_complete_lockstep(lockstep) -> None:
    check_complete(lockstep, "lockstep", "sim", 2.0, set())


def test_timing_json_is_complete_realtime(realtime) -> None:
    _, timing, out = realtime
    assert (out / "timing_samples.npz").exists()
    check_complete(timing, "realtime", "wall", REALTIME_S, set())
    e2e = timing["end_to_end_ms"]["total"]
    ts = timing["computers"]["ground_pc"]
    print(f"\nrealtime end-to-end exposure → PWM: n {e2e['n']}, p50 {e2e['p50']:.1f} ms, "
          f"p99 {e2e['p99']:.1f} ms, max {e2e['max']:.1f} ms; TIMESYNC "
          f"{ts['timesync']['samples']} samples, rtt p50 {ts['timesync']['rtt_us_median']:.0f}"
          f" µs, offset error {ts['timesync_error_us']:+.0f} µs")
