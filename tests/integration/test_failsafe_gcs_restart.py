"""The ground-station process is killed mid-flight and a new one started (realtime): the
vehicle process fails safe (vision stale → hold, modem lost) and then resumes servoing with
the new station — without being restarted itself (tools/split_session.py)."""

from __future__ import annotations

import numpy as np

from tools.split_session import SplitSession, wait_for

DURATION_S = 18.0


def tlog_has(path, text: bytes) -> bool:
    try:
        return text in path.read_bytes()
    except OSError:
        return False


def test_killed_ground_station_fails_safe_and_a_new_one_resumes_servoing(tmp_path):
    out = tmp_path / "restart"
    # T2 far away: this test is about recovery, however slowly the new station starts.
    sess = SplitSession(out, [f"session.duration_s={DURATION_S}", "session.seed=7",
                              "failsafe.vision_descend_s=60.0"])
    try:
        sess.start_vehicle()
        sess.start_station()

        def located(n: int) -> bool:
            sess.check_vehicle_alive()
            st = sess.station_status()
            return st is not None and st["located"] >= n

        wait_for(lambda: located(130), 60, "the first station to locate 130 frames (settled)")
        kill_us = sess.kill_station()
        tlog = out / "modem.tlog"
        # The new station is started as soon as the vehicle has failed safe: the aircraft
        # drifts while it holds, so the sooner the fixes come back the better.
        wait_for(lambda: tlog_has(tlog, b"FS vision_stale"), 20,
                 "the vehicle to report vision stale")
        sess.check_vehicle_alive()
        sess.start_station()
        wait_for(lambda: located(20), 60, "the new station to locate 20 frames")
        s = sess.wait(timeout_s=60)
    finally:
        sess.close()

    kill_s = (kill_us - s["wall_clock_epoch_monotonic_us"]) / 1e6
    # A badly loaded host can starve the camera process into a short hold before the kill:
    # judge the events from the kill on (the kill is stamped when SIGKILL was sent).
    after = [e for e in s["events"] if e["time_s"] >= kill_s]
    causes = [e["cause"] for e in after]
    t = {}
    for e in after:
        t.setdefault(e["cause"], e["time_s"])
    assert "landed" not in causes and "imu_stale" not in causes, causes
    assert causes[0] == "vision_stale" and "vision_recovered" in causes, causes
    reaction = t["vision_stale"] - kill_s
    outage = t["vision_recovered"] - kill_s
    lost = f"{(t['modem_lost'] - kill_s) * 1000:.0f} ms" if "modem_lost" in t else "never"
    print(f"GCS killed at {kill_s:.2f} s: vision_stale after {reaction * 1000:.0f} ms, "
          f"modem_lost after {lost}, servoing again {outage:.2f} s after the kill")
    # Realtime: the station's last fix may still be in flight; the host adds its own delays.
    assert 0.3 <= reaction <= 0.5 + 0.5
    if "modem_lost" in t:  # the new station took longer than link_lost_s to start
        assert 1.5 - 0.2 <= t["modem_lost"] - kill_s <= 1.5 + 0.5
        assert t["modem_restored"] > t["modem_lost"]
        assert t["vision_recovered"] > t["modem_lost"]
    assert t["vision_recovered"] > t["vision_stale"]
    assert s["armed_at_end"] and s["sim_time_s"] >= DURATION_S - 0.01
    d = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    tilt = np.degrees(np.arccos(np.cos(d["theta_rad"]) * np.cos(d["phi_rad"])))
    # Never flips; the recovery from a ~2 s drift (and a loaded host) tilts more than a hover.
    print(f"max tilt {tilt.max():.1f} deg")
    assert tilt.max() < 15.0 and all(np.all(np.isfinite(d[n])) for n in d.dtype.names)
    # Events carry the loop's actual start on the wall clock, truth rows the plant's time.
    stale = (d["t_s"] > t["vision_stale"] + 0.02) & (d["t_s"] < t["vision_recovered"] - 0.001)
    x, y = d["x_m"][stale], d["y_m"][stale]
    assert np.max(np.hypot(x - x[0], y - y[0])) < 0.3  # held without position feedback
    # Back over the setpoint by the end (servoing on the new station's fixes).
    assert abs(d["y_m"][-1] - 1.40) < 0.1 and abs(d["x_m"][-1]) < 0.1
    assert (out / "groundstation-2.log").exists()
