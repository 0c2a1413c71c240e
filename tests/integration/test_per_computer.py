"""Issue 18: the plant, MCU1, MCU2 and the ground station as four processes on real wires.

- lockstep per computer is the in-process flight bit for bit (truth.csv, modem.tlog);
- killing any one of the four ends the session naming it, and leaves no process behind;
- a wire's serialisation and latency are the vehicle-process topology's (KS test).
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import threading
from pathlib import Path

import pytest
from rich.console import Console

from benchmarks.timing_timeline import load_processes
from tools.config import load_config
from tools.per_computer import run_per_computer
from tools.report import report
from tools.session import InProcessSession
from tools.two_process import SessionFailed

FILES = ("truth.csv", "modem.tlog", "fixes.csv")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _inprocess(out: Path, overrides: list[str]) -> InProcessSession:
    s = InProcessSession(load_config(overrides=overrides), out)
    s.run()
    return s


def test_per_computer_lockstep_is_the_inprocess_flight(tmp_path: Path) -> None:
    """3 s of the default stereo hover: the same truth.csv, modem.tlog and fixes.csv."""
    ov = ["session.duration_s=3", "session.seed=7"]
    _inprocess(tmp_path / "ip", ov)
    summary = run_per_computer(tmp_path / "pc", None, ov, gcs="")
    for name in FILES:
        assert _sha(tmp_path / "pc" / name) == _sha(tmp_path / "ip" / name), name
    assert summary["topology"] == "per_computer"
    assert summary["sim_time_s"] == pytest.approx(3.0)
    assert summary["groundstation"]["frames"] >= 50  # the station saw the flight
    for role in ("plant", "mcu1", "mcu2"):
        assert summary["computers"][role]["ended"] == "completed"
        assert (tmp_path / "pc" / f"{role}.log").exists()
    # `sitl report` reads it as the finished session it is, with the in-process one's keys.
    ip = json.loads((tmp_path / "ip" / "summary.json").read_text())
    assert summary["ended"] == "completed" and summary["real_time_factor"] > 0
    rates = summary["rates_hz"]
    assert set(rates) == set(ip["rates_hz"]) - {"vision"}  # the station's own process
    assert rates == pytest.approx({k: ip["rates_hz"][k] for k in rates}, rel=1e-6)
    for key in ("position_source", "setpoint_m", "planned_duration_s"):
        assert summary[key] == ip[key], key
    # Vision's and the attitude estimate's errors, scored across processes (fixes in MCU2's,
    # estimates in MCU1's, truth in the plant's), are the in-process figures exactly; the
    # station's frame counts are merged in.
    for key in ("rms_error_m", "p99_error_m", "frames", "located"):
        assert summary["vision"][key] == ip["vision"][key], key
    assert summary["attitude_error_deg"] == ip["attitude_error_deg"]  # MCU1's vs the plant's
    for leftover in ("exposure_truth.npz", "imu_truth.npz", "attitude_estimates.npz"):
        assert not (tmp_path / "pc" / leftover).exists(), leftover
    con = Console(record=True, width=200)
    report(tmp_path / "pc", False, console=con)
    text = con.export_text()
    assert "session lockstep · seed 7 · 3.0 s · stereo" in text and "INCOMPLETE" not in text


@pytest.mark.slow
def test_per_computer_lockstep_matches_the_pinned_hashes(tmp_path: Path) -> None:
    """The golden hover (10 s, seed 7) per computer hashes as pinned for in-process."""
    from tests.integration.test_golden_hashes import GOLDEN
    from tools import golden_hashes as gh

    run_per_computer(tmp_path, None, gh.overrides(), gcs="")
    for name in gh.FILES:
        assert gh.sha256(tmp_path / name) == GOLDEN["inprocess"][name], name


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.parametrize("victim", ["plant", "mcu1", "mcu2", "groundstation"])
def test_killing_one_process_ends_the_session_naming_it(tmp_path: Path, victim: str) -> None:
    pids: dict[str, int] = {}

    def started(p: dict[str, int]) -> None:
        pids.update(p)
        # Mid-flight: a second into the lockstep run, from another thread.
        threading.Timer(1.0, os.kill, (p[victim], signal.SIGKILL)).start()

    with pytest.raises(SessionFailed) as exc:
        run_per_computer(tmp_path, None, ["session.duration_s=120"], gcs="",
                         on_started=started)
    assert f"the {victim} process was killed by signal 9" in str(exc.value)
    assert set(pids) == {"plant", "mcu1", "mcu2", "groundstation"}
    left = [n for n, pid in pids.items() if not _gone(pid)]
    assert not left, f"still running after the session ended: {left}"


def _jittery(seed: int, std_us: float = 150.0) -> list[str]:
    """Jitter on the IMU line and the CAN bus, so their latency has a distribution."""
    return ["session.duration_s=3", f"session.seed={seed}",
            'imu_link.jitter="normal"', "imu_link.jitter_mean_us=300",
            f"imu_link.jitter_std_us={std_us}",
            'can.jitter="normal"', "can.jitter_mean_us=80", f"can.jitter_std_us={std_us / 3}"]


def test_wire_latency_and_serialisation_match_the_vehicle_process(tmp_path: Path) -> None:
    """What each wire delivered per computer: every announced frame arrived (bytes and
    count the sender's link sent), at the sender's modelled time; its latencies are drawn
    from the vehicle-process topology's distribution (two-sample KS against another seed
    in-process, p > 0.001) — equal sample for sample at the same seed — and the KS test
    does tell a 6× wider jitter apart (p < 0.001)."""
    from scipy.stats import ks_2samp

    run_per_computer(tmp_path / "pc", None, _jittery(7), gcs="")
    wires = json.loads((tmp_path / "pc" / "wires.json").read_text())
    pc = {"imu": wires["plant"]["sent"]["imu_serial"],
          "can12": wires["mcu1"]["sent"]["can12"], "can21": wires["mcu2"]["sent"]["can21"]}
    got = {"imu": wires["mcu1"]["received"]["imu"], "can12": wires["mcu2"]["received"]["can12"],
           "can21": wires["mcu1"]["received"]["can21"]}
    names = {"imu": "imu_serial", "can12": "can_mcu1_to_mcu2", "can21": "can_mcu2_to_mcu1"}
    same = _inprocess(tmp_path / "ip7", _jittery(7)).vehicle.links
    other = _inprocess(tmp_path / "ip8", _jittery(8)).vehicle.links
    wide = _inprocess(tmp_path / "ipw", _jittery(8, std_us=900.0)).vehicle.links
    for w, name in names.items():
        sent, recv = pc[w], got[w]
        assert recv["frames"] == sent["delivered"] > 100, w
        assert sorted(recv["latency_us"]) == sorted(sent["latency_us"]), w
        assert sent["bytes"] == same[name].stats.bytes, w
        assert sent["latency_us"] == [int(x) for x in same[name].latencies_us()], w
        p_same = ks_2samp(sent["latency_us"], other[name].latencies_us()).pvalue
        p_wide = ks_2samp(sent["latency_us"], wide[name].latencies_us()).pvalue
        print(f"{w}: n={len(sent['latency_us'])} KS p vs another seed {p_same:.3g}, "
              f"vs 6x the jitter {p_wide:.3g}")
        assert p_same > 1e-3, w
        assert p_wide < 1e-3, w


def test_per_computer_realtime_flies_on_the_wall_clock(tmp_path: Path) -> None:
    """The same four processes on one wall-clock epoch: every computer releases its tasks
    at their rates on its own clock, the station locates the frames, the hover holds
    (bounds for a loaded 2-core host: this is not the timing benchmark)."""
    s = run_per_computer(tmp_path, None, ["session.duration_s=3"], gcs="", mode="realtime")
    assert s["mode"] == "realtime" and s["topology"] == "per_computer"
    gs = s["groundstation"]
    assert gs["frames"] >= 45 and gs["located"] >= 0.9 * gs["frames"]
    tasks = {r: s["computers"][r]["tasks"] for r in ("plant", "mcu1", "mcu2")}
    assert abs(tasks["mcu1"]["attitude_loop"]["releases"] - 150) <= 2
    assert abs(tasks["plant"]["imu"]["releases"] - 151) <= 2
    assert abs(tasks["mcu2"]["telemetry"]["releases"] - 30) <= 2
    assert tasks["mcu2"]["lateral_loop"]["releases"] >= 0.9 * gs["located"]
    final = s["hover"]["final_position_m"]
    assert all(abs(a - b) < 0.15 for a, b in zip(final, (0.0, 1.40, 0.60), strict=True))
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["mode"] == "realtime" and timing["topology"] == "per_computer"
    assert (tmp_path / "modem.tlog").stat().st_size > 0
    # The release timelines, each process's events apart (benchmarks/timing_timeline.py).
    procs = load_processes(tmp_path)
    assert {r: sorted(t for t in rel if t in ("imu", "camera", "attitude_loop",
                                              "lateral_loop", "telemetry"))
            for r, (rel, _) in procs.items()} == {
        "plant": ["camera", "imu"], "mcu1": ["attitude_loop"],
        "mcu2": ["lateral_loop", "telemetry"]}
    for role, (rel, _) in procs.items():
        assert len(rel["deliveries"]) > 0, role  # every process takes a wire's input
    att = procs["mcu1"][0]["attitude_loop"]
    assert len(att) == tasks["mcu1"]["attitude_loop"]["releases"]
    assert (att[:, 1] >= att[:, 0]).all() and (att[:, 2] >= att[:, 1]).all()
    assert not list(tmp_path.glob("timing_samples_*.npz"))  # merged, not left beside it


@pytest.mark.slow
def test_a_gcs_land_command_reaches_mcu1s_process(tmp_path: Path) -> None:
    """MAV_CMD_NAV_LAND to MCU1 through the station's GCS port, MCU2's radio and the
    command wire to MCU1's process (realtime): acknowledged, and the aircraft lands and
    disarms — MCU1's own program did it."""
    import socket as _socket
    import time

    import numpy as np
    from pymavlink import mavutil

    with _socket.socket(_socket.AF_INET, _socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250,
                                     source_component=190)
    result: dict = {}

    def run() -> None:
        try:
            result["summary"] = run_per_computer(tmp_path, None, ["session.duration_s=10"],
                                                 gcs=f"udpout:127.0.0.1:{port}",
                                                 mode="realtime")
        except Exception as e:  # noqa: BLE001 - surfaced below
            result["error"] = e

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        deadline = time.monotonic() + 60
        hb = None
        while hb is None and time.monotonic() < deadline and "error" not in result:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert hb is not None, result.get("error")
        time.sleep(1.0)
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_NAV_LAND, 0,
                                  0, 0, 0, 0, 0, 0, 0)
        ack = None
        while ack is None and time.monotonic() < deadline:
            m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if m is not None and m.command == mavutil.mavlink.MAV_CMD_NAV_LAND:
                ack = m
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        th.join(timeout=90)
    finally:
        gcs.close()
    assert "error" not in result, result.get("error")
    d = np.genfromtxt(tmp_path / "truth.csv", delimiter=",", names=True)
    assert d["z_m"][-1] < 0.05  # on the ground
    assert np.all(d["pwm1_us"][-20:] == 1000)  # MCU1 disarmed: its motors at minimum


@pytest.mark.slow
def test_sigint_stops_a_per_computer_session_cleanly(tmp_path: Path) -> None:
    """`sitl run --topology per_computer` and Ctrl-C: exit 130, the summary says
    interrupted, truth.csv keeps the flight so far, no child is left."""
    import subprocess
    import sys
    import time

    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "tools.sitl_cli", "run", "--mode",
                             "lockstep", "--topology", "per_computer", "--duration", "300",
                             "--gcs", "", "--no-status", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    truth = out / "plant" / "truth.csv"
    while time.monotonic() < deadline and not (truth.exists() and truth.stat().st_size > 20000):
        time.sleep(0.2)  # until the flight has rows on the disk (flushed every 100 ms)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "interrupted" and summary["sim_time_s"] > 0.3
    assert "interrupted" in err
    left = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if str(out) in (d / "cmdline").read_bytes().decode(errors="replace"):
                    left.append(d.name)
            except OSError:
                continue
    assert not left, f"processes of the session still running: {left}"
