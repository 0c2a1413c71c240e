"""Two-process sessions: MAVLink over UDP between the vehicle and the ground station."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from tools.config import load_config
from tools.session import InProcessSession
from tools.two_process import SessionFailed, run_two_process

ROOT = Path(__file__).resolve().parents[2]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def lockstep_30s(tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("lockstep30")
    return run_two_process("lockstep", out, None, ["session.seed=7", "session.duration_s=30"]), out


def test_lockstep_paper_hover_meets_the_bounds(lockstep_30s):
    s, out = lockstep_30s
    assert s["mode"] == "lockstep"
    h = s["hover"]
    assert h["rms_xy_m"] <= 0.03 and h["rms_z_m"] <= 0.03 and h["max_tilt_deg"] <= 5
    assert s["vision"]["located"] >= 0.99 * s["vision"]["frames"]
    for name in ("vehicle.log", "groundstation.log", "modem.tlog", "truth.csv",
                 "groundstation.json", "calibration.yaml"):
        assert (out / name).exists(), name
    assert s["links"]["modem_up"]["delivered"] > 500
    assert s["latency_ms"]["modem"]["p50"] > 0
    # The live view's clock is session time (not the station's uptime, which counts its
    # start-up), and its FPS the cameras' 1/55 ms.
    from groundstation.status_view import read_status, render

    st = read_status(out / "status.json")
    assert 29.8 <= st["session_s"] <= 30.0 and st["fps"] == pytest.approx(1e6 / 55_000, rel=1e-3)
    assert st["flight_mode"] == "guided" and st["landed_state"] == "in_air"
    from rich.console import Console

    con = Console(width=120, record=True)
    con.print(render(st, "lockstep", 30.0))
    view = con.export_text()
    assert "30.0 s of 30 s" in view or "29.9 s of 30 s" in view
    assert "18.18 FPS" in view and "mode guided" in view


def test_lockstep_and_inprocess_give_bit_identical_modem_tlogs(tmp_path):
    args = ["session.seed=7", "session.duration_s=4"]
    a = tmp_path / "a"
    b = tmp_path / "b"
    c = tmp_path / "c"
    s = run_two_process("lockstep", a, None, args)
    run_two_process("lockstep", b, None, args)
    InProcessSession(load_config(overrides=args), c).run()
    # The lookahead was at work (issue 17): every frame but the first handed over at its
    # exposure, its DONE taken later than the frame was sent; the station's lead is the
    # modelled processing time.
    ls = s["lockstep"]
    assert ls["lead_us"] == 10_000
    assert ls["frames_sent_at_exposure"] >= s["frames_sent"] - 1 > 50
    assert ls["dones_deferred"] >= s["frames_sent"] - 1
    hashes = {sha(d / "modem.tlog") for d in (a, b, c)}
    assert len(hashes) == 1, "modem tlogs differ between lockstep and inprocess runs"
    assert sha(a / "truth.csv") == sha(c / "truth.csv")
    # A different seed really changes the flight (the test can fail).
    d = tmp_path / "d"
    InProcessSession(load_config(overrides=["session.seed=8", "session.duration_s=4"]), d).run()
    assert sha(d / "modem.tlog") != sha(c / "modem.tlog")


def test_tlog_reads_back_with_pymavlink_with_zero_bad_frames(lockstep_30s):
    _, out = lockstep_30s
    m = mavutil.mavlink_connection(str(out / "modem.tlog"))
    kinds: dict[str, int] = {}
    bad = 0
    last = 0.0
    while (msg := m.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            bad += 1
            continue
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        assert msg._timestamp >= last  # stamps in order
        last = msg._timestamp
    assert bad == 0
    for k in ("LANDING_TARGET", "ATTITUDE", "HEARTBEAT", "SERVO_OUTPUT_RAW",
              "LOCAL_POSITION_NED"):
        assert kinds.get(k, 0) > 0, k


def test_9600_baud_modem_serialises_each_target_sighting_by_its_length(tmp_path):
    cfg = load_config(overrides=["session.duration_s=3", "modem.baud=9600",
                                 "modem.propagation_us=0"])
    s = InProcessSession(cfg, tmp_path)
    s.run()
    recs = s.vehicle.radio.modem_up.records
    assert recs
    for r in recs:
        assert r.tx_end_us - r.tx_start_us == -(-r.nbytes * 10 * 1_000_000 // 9600)
    # LANDING_TARGET frames (the default fix) were on that link at their true length.
    m = mavutil.mavlink_connection(str(tmp_path / "modem.tlog"))
    lengths = set()
    while (msg := m.recv_match(type="LANDING_TARGET")) is not None:
        lengths.add(len(msg.get_msgbuf()))
    assert lengths and lengths <= {r.nbytes for r in recs}


def test_realtime_paper_hover_meets_the_bounds(tmp_path):
    s = run_two_process("realtime", tmp_path, None, ["session.seed=7", "session.duration_s=30"])
    h = s["hover"]
    print(f"realtime: rms_xy {h['rms_xy_m']:.4f} m, attitude loop {s['rates_hz']['attitude_loop']}"
          f" Hz, modem p99 {s['latency_ms']['modem']['p99']} ms")
    assert s["mode"] == "realtime"
    assert h["rms_xy_m"] <= 0.03 and h["rms_z_m"] <= 0.03 and h["max_tilt_deg"] <= 5
    assert s["rates_hz"]["attitude_loop"] == pytest.approx(50.0, rel=1e-3)
    assert s["vision"]["located"] >= 0.99 * s["vision"]["frames"]


def test_a_killed_ground_station_ends_the_session_and_is_named(tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "realtime", "--duration",
         "60", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    deadline = time.monotonic() + 60
    while not (out / "groundstation.log").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(2.0)  # let the session get going
    subprocess.run(["pkill", "-KILL", "-f", f"groundstation.cli run .*{out}"], check=False)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 1
    assert "groundstation" in err or "vehicle" in err
    assert "session failed" in err


def test_bad_config_exits_2_before_starting_anything(tmp_path):
    out = tmp_path / "bad"
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "lockstep",
                        "--out", str(out), "--set", "vision.nope=1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "vision.nope" in r.stderr
    assert not out.exists()


def test_session_failed_is_raised_with_the_childs_name(tmp_path):
    # A config only the children see as wrong cannot exist (the CLI validates first), so
    # break the vehicle directly: an impossible duration is rejected by the vehicle process.
    with pytest.raises(SessionFailed, match="vehicle"):
        run_two_process("lockstep", tmp_path, None, ["session.duration_s=-1"])
    log = (tmp_path / "vehicle.log").read_text()
    assert "duration_s" in log


def test_truth_port_carries_hil_state_quaternion_and_never_the_modem(tmp_path):
    import socket as _s

    with _s.socket(_s.AF_INET, _s.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(30)
        port = rx.getsockname()[1]
        run_two_process("lockstep", tmp_path, None, ["session.duration_s=2"], gcs="",
                        truth=f"udpout:127.0.0.1:{port}")
        rx.settimeout(0.5)
        m = mavutil.mavlink.MAVLink(None)
        kinds = set()
        n = 0
        try:
            while True:
                for msg in m.parse_buffer(rx.recv(65536)) or []:
                    kinds.add(msg.get_type())
                    n += 1
        except TimeoutError:
            pass
    assert kinds == {"HIL_STATE_QUATERNION"}
    assert n >= 90  # 50 Hz for 2 s
    tlog = mavutil.mavlink_connection(str(tmp_path / "modem.tlog"))
    while (msg := tlog.recv_match()) is not None:
        assert msg.get_type() != "HIL_STATE_QUATERNION"
