"""Seed 003's landing as a session vehicle: `sitl run --config configs/landing.toml`.

Issue 16's session line, in process: the file is a session config (`[vehicle] kind =
"landing"`, the landing's sections under `[landing]`, bad keys named, exit 2); the pad
camera's frames reach the pad vision on the ground side, LANDING_TARGET comes back over the
modem model, and the session's trajectory is the harness's (`tools.landing_harness`, written
independently of the session's wiring) bit for bit. The full landing (~18 s of CPU) is `slow`;
the suite flies its first 3 s.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from firmware_sim.landing_config import landing_config_of, load_landing_config
from groundstation.cli import main as gs_main
from protocol.tlog import TlogReader
from tools.config import load_config
from tools.landing_harness import run_landing
from tools.report import report
from tools.session import InProcessSession
from tools.sitl_cli import main as sitl_main
from tools.two_process import run_two_process

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / "configs" / "landing.toml")


def truth_rows(path: Path) -> dict[float, list[float]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["t_s", "x_m", "y_m", "z_m"]
    return {float(r[0]): [float(v) for v in r[1:]] for r in rows[1:]}


def test_the_config_is_a_session_config_and_bad_keys_exit_2(tmp_path, capsys):
    cfg = load_config(CONFIG)
    assert cfg.vehicle.kind == "landing" and cfg.session.position_source == "pad_camera"
    # the harness reads the same file to the same landing
    assert landing_config_of(cfg) == load_landing_config(CONFIG)
    out = tmp_path / "bad"
    for bad, key in (("landing.noise.nosuch=1", "landing.noise.nosuch"),
                     ("landing.pad_camera.mount='up'", "landing.pad_camera.mount"),
                     ("session.position_source='stereo'", "session.position_source")):
        assert sitl_main(["run", "--config", CONFIG, "--out", str(out), "--set", bad]) == 2
        assert key in capsys.readouterr().err
        assert not out.exists()  # nothing started
    # the station refuses a reference that is not one, naming the flag (exit 2)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a reference")
    assert gs_main(["run", "--pad-reference", str(bad), "--video", "127.0.0.1:9",
                    "--lockstep", "--downlink", "udpin:127.0.0.1:0",
                    "--uplink", "udpout:127.0.0.1:9", "--no-status"]) == 2
    assert "--pad-reference" in capsys.readouterr().err


def test_inprocess_is_the_harness_bit_for_bit_and_descends_on_fixes(tmp_path):
    cfg = load_config(CONFIG, ["session.duration_s=3.0"])
    session = InProcessSession(cfg, tmp_path)
    summary = session.run()
    harness = run_landing(landing_config_of(cfg))
    rows = truth_rows(tmp_path / "truth.csv")
    common = [i for i, t in enumerate(harness.t) if t in rows]
    assert len(common) >= 140  # the harness logs at 50 Hz, truth.csv at 100 Hz
    got = np.array([rows[harness.t[i]][0:6] for i in common])
    want = np.hstack([harness.position[common], harness.velocity[common]])
    assert np.array_equal(got, want)
    # the same fixes left the ground side, and the vehicle used them all
    sent = session.ground.station.sent
    assert [s[:2] for s in sent] == [(round(t * 1e6), round(e * 1e6))
                                     for e, t in harness.fixes[:, :2]]  # (send, exposure)
    assert np.array_equal(np.array([s[2] for s in sent]), harness.fixes[:, 2:5])
    L = summary["landing"]
    assert L["outcome"] == "not landed (duration reached)" and L["touchdown"] is None
    assert summary["vision"]["fixes"] == len(sent) > 80 and L["filter_fixes"] >= len(sent) - 2
    assert L["bad_messages"] == 0
    # what a user sees after 3 s: going down and towards the pad on fixes arriving
    first, last = rows[min(rows)], rows[max(rows)]
    assert last[2] > first[2] + 0.1  # z down: descending
    assert math.hypot(*last[0:2]) < math.hypot(*first[0:2])
    # modem.tlog: every LANDING_TARGET the vehicle received, stamped at its arrival
    msgs = [(t, m) for t, m in TlogReader(tmp_path / "modem.tlog")]
    targets = [t for t, m in msgs if m.get_type() == "LANDING_TARGET"]
    assert len(targets) == summary["links"]["modem"]["delivered"]
    assert all(t - s[0] >= 5000 for t, s in zip(targets, sent, strict=False))
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["end_to_end_ms"]["total"]["p50"] > 20.0 + 2.0  # vision + USB at least
    # sitl report: the landing's table, not the octorotor's hover
    text = _report(tmp_path)
    assert "landing from [2.0, 1.0, -5.0] m" in text and "not landed" in text
    # a killed session (no summary.json): the report says where truth.csv left the vehicle
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "truth.csv").write_bytes((tmp_path / "truth.csv").read_bytes())
    text = _report(killed)
    assert "INCOMPLETE" in text and "from the pad centre" in text


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_lockstep_is_inprocess_bit_for_bit(tmp_path):
    a, b = tmp_path / "inprocess", tmp_path / "lockstep"
    args = ["session.duration_s=2.0"]
    InProcessSession(load_config(CONFIG, args), a).run()
    s = run_two_process("lockstep", b, CONFIG, args, gcs="", timeout_s=120)
    assert s["mode"] == "lockstep" and s["ended"] == "completed"
    for name in ("truth.csv", "modem.tlog"):
        assert sha(a / name) == sha(b / name), name
    # the frames crossed the video stream to `groundstation run`'s pad vision, and every
    # fix it made came back over the modem and was used
    assert s["groundstation"]["vision"]["frames"] == s["frames_sent"] >= 59
    assert s["vision"]["fixes"] == s["groundstation"]["uplink_datagrams"] \
        == s["links"]["modem"]["delivered"] >= s["landing"]["filter_fixes"] >= 55


def test_realtime_landing_renders_in_the_camera_process_and_descends(tmp_path):
    s = run_two_process("realtime", tmp_path, CONFIG, ["session.duration_s=3.0"], gcs="",
                        timeout_s=120)
    assert s["mode"] == "realtime" and s["ended"] == "completed"
    cam = s["camera_process"]  # the pad camera rendered off the vehicle's scheduler
    assert cam["requests"] >= 85 and cam["frames_sent"] >= 0.9 * cam["requests"]
    assert s["rates_hz"]["physics"] == pytest.approx(1000.0, rel=0.05)
    # the station's pad vision answered on the host's clock, and the vehicle used its fixes
    assert s["vision"]["frames"] >= 0.9 * cam["frames_sent"]
    assert s["landing"]["filter_fixes"] >= 60 and s["landing"]["bad_messages"] == 0
    assert 20.0 < s["latency_ms"]["fix"]["p50"] < 250.0
    rows = truth_rows(tmp_path / "truth.csv")
    first, last = rows[min(rows)], rows[max(rows)]
    assert last[2] > first[2] + 0.05  # descending
    assert math.hypot(*last[0:2]) < math.hypot(*first[0:2]) + 0.05


def _report(dir_: Path, plots: bool = False) -> str:
    buf = io.StringIO()
    report(dir_, plots, Console(file=buf, width=200))
    return buf.getvalue()


@pytest.mark.slow
def test_full_landing_from_the_seed_start_through_the_cli(tmp_path, capsys):
    out = tmp_path / "run"
    assert sitl_main(["run", "--mode", "inprocess", "--config", CONFIG, "--out",
                      str(out)]) == 0
    assert "touchdown at" in capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    td = s["landing"]["touchdown"]
    assert s["landing"]["outcome"] == "landed"
    assert td["position_error_m"] < 0.1 and 0.05 < td["vertical_speed_m_s"] <= 0.5
    assert s["sim_time_s"] < td["t_s"] + 0.6  # ended after touchdown, not at 30 s
    res = run_landing(replace(load_landing_config(CONFIG)))
    assert res.touchdown is not None
    assert td["t_s"] == res.touchdown.t_us * 1e-6
    assert td["position_ned_m"] == list(res.touchdown.position_ned_m)
    assert td["vertical_speed_m_s"] == res.touchdown.vertical_speed_m_s
    text = _report(out, plots=True)
    assert f"{td['position_error_m'] * 100:.1f}" in text and "landed" in text
    assert (out / "landing.png").stat().st_size > 10_000
