"""The ground station on the paper's rig: two cameras (here two video files read through
cv2.VideoCapture) and a serial modem (here a pair of pseudo-terminals joined like a null-modem
cable), with a vehicle process on the other end of the serial line.

The video files are rendered by the simulator's cameras at the paper's hover (tools/
render_sample.py); the station stamps each pair on its own clock at the grab and re-stamps
the fix on the vehicle's clock with the TIMESYNC offset, so the vehicle — which only knows
its own clock — accepts them (its plausibility window is 1 s old … 50 ms ahead).
"""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from protocol.transports import create_pty

ROOT = Path(__file__).resolve().parents[2]
PAIRS = 80  # 4.4 s of video at 55 ms


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sample")
    r = subprocess.run([sys.executable, "-m", "tools.render_sample", "--out", str(out),
                        "--frames", str(PAIRS)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    return out


class NullModem:
    """Two ptys whose masters are joined: each end's slave path is a serial device."""

    def __init__(self) -> None:
        self.a, self.b = create_pty(), create_pty()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._relay, daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        fa, fb = self.a.fileno(), self.b.fileno()
        while not self._stop.is_set():
            ready, _, _ = select.select([fa, fb], [], [], 0.05)
            if fa in ready:
                self.b.write(self.a.read())
            if fb in ready:
                self.a.write(self.b.read())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.a.close()
        self.b.close()


def test_cameras_from_video_files_and_a_serial_modem_reach_a_vehicle(tmp_path, sample):
    cable = NullModem()
    vout, gout = tmp_path / "vehicle", tmp_path / "station"
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim.cli", "--mode", "realtime", "--radio",
         f"{cable.a.slave_path},57600", "--video-port", "0", "--out", str(vout),
         "--set", "session.duration_s=600"], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (vout / "truth.csv").exists():  # the vehicle flies (its clock started)
            assert vehicle.poll() is None, vehicle.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.1)
        gs = subprocess.run(
            [sys.executable, "-m", "groundstation.cli", "run", "--calibration",
             str(sample / "calibration.yaml"), "--cameras",
             f"{sample / 'left.avi'},{sample / 'right.avi'}", "--modem",
             f"{cable.b.slave_path},57600", "--gcs", "", "--out", str(gout), "--no-status"],
            cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert gs.returncode == 0, gs.stderr
        # firmware-sim on its own: SIGTERM ends its side cleanly (summary written, 143).
        vehicle.send_signal(signal.SIGTERM)
        vlog, _ = vehicle.communicate(timeout=60)
    finally:
        if vehicle.poll() is None:
            vehicle.kill()
            vehicle.wait()
        cable.close()
    assert vehicle.returncode == 143, vlog
    assert "Traceback" not in vlog + gs.stderr
    station = json.loads((gout / "groundstation.json").read_text())
    s = json.loads((vout / "summary.json").read_text())
    print(f"\nstation: {station['frames']} pairs, {station['located']} located, "
          f"{station['fixes_unsynced']} held before TIMESYNC, modem {station['modem']}; "
          f"vehicle: {s['counters']['uplink_messages']}, rejected {s['rejected']}")
    assert station["ended"] == "completed" and station["frames"] == PAIRS  # the whole video
    assert station["located"] == PAIRS
    assert station["modem"]["datagram"] is False and station["modem"]["bad_frames"] == 0
    assert station["timesync"]["samples"] >= 1
    sent = station["located"] - station["fixes_unsynced"]
    assert sent >= PAIRS // 2
    # The vehicle got them over the serial line and used them: none refused as stale or
    # from the future, so the TIMESYNC re-stamping put them on its clock.
    assert s["counters"]["uplink_messages"]["LANDING_TARGET"] == sent  # the default fix
    assert s["counters"]["position_fixes_used"] == sent
    assert not any(k.startswith("modem_up.") for k in s["rejected"]), s["rejected"]
    assert s["ended"] == "interrupted" and s["interrupted_by"] == "SIGTERM"
    # And the telemetry came back down the same serial line to the station.
    assert station["downlink_messages"].get("SYS_STATUS", 0) >= 1
    assert station["downlink_messages"].get("HEARTBEAT", 0) >= 2
