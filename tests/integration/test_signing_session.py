"""With signing on, no forged, unsigned or replayed command takes effect (issue 7.2).

An in-process session (ideal position sensor: fast, and the fixes do not ride the modem)
with a signing key on the vehicle. A GCS without the key, one with a wrong key and a
replayer of recorded genuine frames send COMMAND_LONG disarm, PARAM_SET SP_X and
VISION_POSITION_ESTIMATE: none takes effect and each is counted by cause; the same
commands correctly signed do take effect. A lockstep two-process session with a key file
flies normally with the station signing its uplink.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from protocol import signing as mavsign
from tools.config import load_config
from tools.session import InProcessSession

REPO = Path(__file__).resolve().parents[2]
PASSPHRASE = "octo sitl test key"
KEY = mavsign.key_from_passphrase(PASSPHRASE)


def _gcs(key: bytes | None, timestamp: int = 10) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, 255, 190)
    if key is not None:
        mavsign.enable(mav, key, timestamp=timestamp)
    return mav


def _disarm(mav: mavlink2.MAVLink) -> bytes:
    return bytes(mavlink2.MAVLink_command_long_message(
        1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))


def _param(mav: mavlink2.MAVLink, value: float) -> bytes:
    return bytes(mavlink2.MAVLink_param_set_message(
        1, 2, b"SP_X", value, mavlink2.MAV_PARAM_TYPE_REAL32).pack(mav))


def _fix(mav: mavlink2.MAVLink, usec: int) -> bytes:
    return bytes(mavlink2.MAVLink_vision_position_estimate_message(
        usec=usec, x=1.4, y=0.0, z=-0.6, roll=0, pitch=0, yaw=math.nan,
        covariance=[math.nan] + [0.0] * 20, reset_counter=0).pack(mav))


def test_only_correctly_signed_commands_take_effect() -> None:
    cfg = load_config(None, ['session.position_source="ideal"', "session.duration_s=4.0"])
    s = InProcessSession(cfg, signing_key=KEY)
    v = s.vehicle
    good = _gcs(KEY)
    genuine_param = _param(good, 0.2)  # recorded by an eavesdropper, replayed later
    genuine_fix = _fix(good, 1_500_000)
    plan: list[tuple[int, bytes]] = [(1_000_000, genuine_param), (1_500_100, genuine_fix)]
    n_attacks = 0
    for i, attacker in enumerate((_gcs(None), _gcs(mavsign.key_from_passphrase("guess"),
                                                   timestamp=1 << 40))):
        t0 = 2_000_000 + i * 100_000
        for k, frame in enumerate((_disarm(attacker), _param(attacker, 5.0),
                                   _fix(attacker, t0))):
            plan.append((t0 + k * 1000, frame))
            n_attacks += 1
    plan.append((2_500_000, _param(good, 0.3)))
    for k, frame in enumerate((genuine_param, genuine_fix, genuine_param)):
        plan.append((2_600_000 + k * 1000, frame))  # replays
    n_replays = 3
    observed: dict[str, object] = {}

    def snapshot() -> None:
        observed.update(armed=v.mcu1.armed, sp_x=v.services.params2["SP_X"],
                        fixes=v.radio.uplink_counts.get("VISION_POSITION_ESTIMATE", 0))

    plan.append((3_000_000, _disarm(good)))
    for t, frame in plan:
        s.sched.at(t, v.radio_receive, t, frame)
    s.sched.at(2_999_000, snapshot)
    summary = s.run()
    assert observed == {"armed": True, "sp_x": 0.30000001192092896, "fixes": 1}
    assert not v.mcu1.armed  # the signed disarm at 3 s did take effect
    rej = {k: n for k, n in summary["rejected"].items() if k.startswith("modem_up.")}
    assert rej == {"modem_up.unsigned": 3, "modem_up.bad_signature": 3,
                   "modem_up.replay": n_replays}
    assert n_attacks == 6 and summary["signing"] is True
    assert summary["ingress"]["modem_up"]["accepted"] == 4


def test_lockstep_session_with_a_key_file_signs_the_uplink(tmp_path: Path) -> None:
    key = tmp_path / "signing.key"
    key.write_text(PASSPHRASE + "\n")
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "lockstep",
                        "--duration", "3", "--out", str(out), "--gcs", "", "--no-status",
                        "--signing-key", str(key)], cwd=REPO, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["signing"] is True and summary["groundstation"]["signing"] is True
    assert summary["rejected"] == {}
    assert summary["counters"]["position_fixes_used"] > 40
    assert "signing is OFF" not in (out / "groundstation.log").read_text()
    # Every uplink frame in the modem log is signed (incompatibility flag 0x01).
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(out / "modem.tlog"))
    uplink = 0
    while (m := log.recv_match()) is not None:
        if m.get_srcSystem() == 255:
            uplink += 1
            assert m.get_msgbuf()[2] & mavlink2.MAVLINK_IFLAG_SIGNED
    assert uplink > 40
