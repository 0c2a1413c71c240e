"""The modem under load (issue 12): a busy or hostile GCS never starves the position fixes.

* Admission: the ground station refuses, at its GCS port, exactly what the vehicle's radio
  would refuse (same cause) — judged here by a real `VehicleSim` radio on the same frames.
* A flood of hostile datagrams at the GCS port during a stereo hover at the default
  57 600 baud changes nothing: the flight is bit for bit the flight without it, nothing
  crosses the modem, every input is counted at the ``gcs`` ingress.
* A GCS that asks for the whole parameter list, sends HEARTBEATs at 1 Hz and streams
  COMMAND_LONG at 50 Hz (2 250 bytes/s, more than the 960 bytes/s of the wire) during a
  9 600-baud session does not make vision stale; the GCS still gets its parameters.
* Lockstep and in-process stay bit-identical when the station's sender queues (9 600 baud:
  a fix takes 50 ms of each 55 ms frame period, so the HEARTBEAT waits and TICKs happen).
"""

from __future__ import annotations

import csv
import hashlib
from collections import Counter
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from groundstation.ingress import StationIngress
from groundstation.station import GCS_COMPID, GCS_SYSID
from protocol.link import default_modem
from tools.config import load_config
from tools.fuzz import HostileInputs, _disarm, _param_set, _vision, starvation_signs
from tools.session import InProcessSession
from tools.two_process import run_two_process

ARRIVAL_US = 5_000_000  # when the vehicle judges; the fuzz's fixes are stamped 5 s


def _vehicle_verdicts(frames: list[bytes]) -> list[tuple[str, ...]]:
    """(accepted | cause, …) of each datagram at a real vehicle radio, at ARRIVAL_US."""
    s = InProcessSession(load_config(None, ['session.position_source="ideal"',
                                            "session.duration_s=0.1"]))
    v = s.vehicle
    s.clock.sleep_until(ARRIVAL_US)
    out = []
    for f in frames:
        ledger = v.radio.uplink_ledger
        before_acc, before_rej = ledger.accepted, Counter(ledger.rejected)
        v.radio.arrives(f, 0)
        new = Counter(ledger.rejected) - before_rej
        out.append(("accepted",) * (ledger.accepted - before_acc) + tuple(sorted(new.elements())))
    return out


def test_the_station_refuses_exactly_what_the_vehicle_would() -> None:
    gen = HostileInputs(seed=21)
    mav = mavlink2.MAVLink(None, 255, 191)
    frames = [gen.next()[0] for _ in range(3000)]
    # ... and frames the vehicle takes, so that "accepted" is tested too.
    frames += [_vision(mav, 0.0, 1.4, -0.6, ARRIVAL_US - 30_000), _param_set(mav, 0.1),
               _disarm(mav), bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)),
               bytes(mav.param_request_list_encode(1, 0).pack(mav))]
    want = _vehicle_verdicts(frames)
    ing = StationIngress(GCS_SYSID, GCS_COMPID)
    prop = default_modem().propagation_us
    got = []
    for f in frames:
        before_acc, before_rej = ing.gcs.accepted, Counter(ing.gcs.rejected)
        # The station judges at the session time that makes the fastest arrival ARRIVAL_US.
        admitted = ing.gcs_frames(f, ARRIVAL_US - default_modem().serialisation_us(len(f))
                                  - prop, lambda fr: default_modem().serialisation_us(
                                      len(fr)) + prop)
        new = Counter(ing.gcs.rejected) - before_rej
        assert len(admitted) == ing.gcs.accepted - before_acc
        got.append(("accepted",) * len(admitted) + tuple(sorted(new.elements())))
    assert got == want
    verdicts = Counter(v for vs in want for v in vs)
    assert verdicts["accepted"] >= 5 and len(verdicts) >= 12, verdicts  # many causes seen


def _stereo(overrides: list[str], gcs: list[tuple[int, bytes]] | None = None
            ) -> tuple[InProcessSession, dict]:
    s = InProcessSession(load_config(None, overrides))
    for t, d in gcs or []:
        s.sched.at(t, s.gcs_send, d)
    return s, s.run()


def test_a_hostile_gcs_flood_at_57600_baud_changes_nothing(tmp_path: Path) -> None:
    n = 20_000
    gen = HostileInputs(seed=4)
    flood = [(1_000_000 + k * 300, gen.next()[0]) for k in range(n)]  # 3 300 per second
    args = ["session.duration_s=8", "session.settle_window_s=4"]
    quiet, base = _stereo(args)
    loud, summary = _stereo(args, flood)
    assert loud.cfg.modem.baud == 57600  # the default modem
    for attr in ("pos", "vel", "q", "rates"):  # the same flight, bit for bit
        assert np.array_equal(np.asarray(getattr(loud.plant, attr)),
                              np.asarray(getattr(quiet.plant, attr)))
    assert summary["hover"] == base["hover"]
    # Every input judged at the station's GCS port, none forwarded, none refused past it.
    assert summary["ingress"]["gcs"] == {"inputs": n, "accepted": 0, "rejected": n}
    assert not any(k.startswith("modem_up.") for k in summary["rejected"])
    gcs = summary["modem"]["up"]["classes"]["gcs"]
    assert gcs["offered"] == gcs["sent"] == 0
    assert summary["links"]["modem_up"] == base["links"]["modem_up"]


def _chatty_gcs(duration_s: float) -> list[tuple[int, bytes]]:
    """Full parameter list at 2 s, HEARTBEAT 1 Hz, COMMAND_LONG (REQUEST_MESSAGE
    AUTOPILOT_VERSION, as GCSs ask on connect) at 50 Hz from 1 s."""
    mav = mavlink2.MAVLink(None, 255, 191)
    out = [(2_000_000, bytes(mav.param_request_list_encode(1, 0).pack(mav)))]
    end = int(duration_s * 1e6)
    out += [(t, bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)))
            for t in range(300_000, end, 1_000_000)]
    out += [(t, bytes(mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav)))
            for t in range(1_000_000, end, 20_000)]
    return sorted(out, key=lambda x: x[0])


def test_a_chatty_gcs_at_9600_baud_does_not_make_vision_stale() -> None:
    args = ["modem.baud=9600", "session.duration_s=20"]
    quiet_s, quiet = _stereo(args)
    s, summary = _stereo(args, _chatty_gcs(20.0))
    assert not [e for e in summary["events"] if e["cause"].startswith("vision")], \
        summary["events"]
    # At 9 600 baud the fix stream alone does not fit (a 72-byte LANDING_TARGET 18.2 times a
    # second is 1 310 B/s, 136 % of the 960 B/s wire): newest-fix-wins carries what the wire
    # can, ≈ 13 Hz in the quiet session; with a GCS waiting the fixes yield it its share and
    # keep 1 − gcs_share of the wire (≈ 10 Hz).
    used, quiet_used = (x["counters"]["position_fixes_used"] for x in (summary, quiet))
    share = s.cfg.uplink.gcs_share
    assert quiet_used >= 0.65 * quiet["vision"]["located"]
    assert used >= 0.95 * (1 - share) * quiet_used
    h = summary["hover"]
    assert h["rms_xy_m"] <= 0.03 and h["rms_z_m"] <= 0.03 and h["max_tilt_deg"] <= 5
    up = summary["modem"]["up"]["classes"]
    # The GCS offered far more than the wire carries: most of it dropped (counted), and a
    # queued fix never waited behind more than one frame already on the wire, once the
    # station's own backlog is counted (its own HEARTBEAT: 50 + 22 ms > 55 ms).
    assert up["gcs"]["offered"] > 900 and up["gcs"]["sent"] > 10
    assert sum(up["gcs"]["dropped"].values()) + up["gcs"]["queued_at_end"] \
        == up["gcs"]["offered"] - up["gcs"]["sent"]
    fix = up["position_fix"]
    # Every fix went out or was superseded by a newer one — none sent late: a fix waits at
    # most until the next one replaces it (a frame period) plus the frame already on the
    # wire (a 72-byte fix, 75 ms, is the longest the station or this GCS sends).
    assert fix["offered"] == fix["sent"] + fix["dropped"]["superseded"] + fix["queued_at_end"]
    assert sum(fix["dropped"].values()) == fix["dropped"]["superseded"]
    assert fix["queue_delay_ms"]["max"] <= 55.0 + s.cfg.modem.serialisation_us(72) / 1000
    # The GCS was served: its parameter list came down in full, its commands were answered.
    st = s.station.status.downlink_messages
    assert st.get("PARAM_VALUE", 0) >= 23 and st.get("COMMAND_ACK", 0) > 10  # the full list
    # The downlink's telemetry was thinned to fit 9 600 baud and its queue stayed bounded.
    plan = summary["modem"]["telemetry_plan"]
    assert plan["telemetry_Bps_worst_case"] <= plan["budget_Bps"]
    assert plan["rates_hz"]["ATTITUDE"] == 2.5
    down = summary["modem"]["down"]["classes"]
    assert all(c["queued_at_end"] <= 8 for c in down.values())


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_lockstep_and_inprocess_are_bit_identical_while_the_sender_queues(tmp_path) -> None:
    args = ["session.seed=7", "session.duration_s=3", "modem.baud=9600"]
    run_two_process("lockstep", tmp_path / "a", None, args, gcs="")
    s = InProcessSession(load_config(overrides=args), tmp_path / "b")
    summary = s.run()
    assert summary["modem"]["up"]["classes"]["station"]["queue_delay_ms"]["max"] > 0
    for name in ("modem.tlog", "truth.csv", "fixes.csv"):
        assert _sha(tmp_path / "a" / name) == _sha(tmp_path / "b" / name), name


#: A fix that reaches MCU2 this long after its exposure waited on the ground PC, not on the
#: modem: the sender never holds a fix longer than the next one's arrival (newest wins,
#: 55 ms), and the wire adds at most one frame (~150 ms at 9 600 baud).
GROUND_PC_STALLED_S = 0.3


def _ground_pc_stalled_s(session_dir: Path) -> float:
    """The oldest fix MCU2 received (received − exposure, s; fixes.csv): above
    `GROUND_PC_STALLED_S`, the ground PC's process was not run for that long (a starved host:
    the frames waited for it), whatever the modem did."""
    with open(session_dir / "fixes.csv", newline="", encoding="ascii") as f:
        ages = [float(r["received_s"]) - float(r["exposure_s"]) for r in csv.DictReader(f)]
    return max(ages, default=0.0)


def _host_kept_up(summary: dict, timing: dict, session_dir: Path | None = None) -> bool:
    """No sign that the 2-core host starved the session (`tools.fuzz.starvation_signs`, no
    MCU1 release 100 ms late, and — with `session_dir` — no fix that waited on the ground PC).
    A starved host makes vision stale with or without a GCS (frames are not rendered or not
    processed in time)."""
    att = timing["tasks"]["attitude_loop"]["release_error_us"]["max"]
    stalled = _ground_pc_stalled_s(session_dir) if session_dir is not None else 0.0
    print(f"host: starvation signs {starvation_signs(summary)}, MCU1 max release error "
          f"{att / 1000:.1f} ms, oldest fix {stalled * 1000:.0f} ms")
    return not starvation_signs(summary) and att < 100_000 and stalled < GROUND_PC_STALLED_S


def test_a_chatty_gcs_in_a_realtime_9600_baud_session(tmp_path: Path) -> None:
    """The same GCS on a real UDP port of a realtime session: the station paces what it
    forwards on its own clock; the fixes wait at most one GCS frame, the GCS gets its
    parameters, and (when the host kept real time) vision never goes stale."""
    import json
    import socket
    import threading
    import time

    from pymavlink import mavutil

    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.2)
    got: Counter[str] = Counter()
    result: dict = {}

    def session() -> None:
        result["summary"] = run_two_process(
            "realtime", tmp_path / "rt", None, ["modem.baud=9600", "session.duration_s=12"],
            gcs=f"udpout:127.0.0.1:{gcs.getsockname()[1]}")

    th = threading.Thread(target=session, daemon=True)
    th.start()
    parser = mavutil.mavlink.MAVLink(None)
    mav = mavlink2.MAVLink(None, 255, 191)
    station = None
    t_first = None
    next_hb = next_cmd = 0.0
    asked = False
    while th.is_alive():
        try:
            data, addr = gcs.recvfrom(65536)
            station = station or addr
            t_first = t_first or time.monotonic()
            for m in parser.parse_buffer(data) or []:
                got[m.get_type()] += 1
        except TimeoutError:
            pass
        if station is None:
            continue
        now = time.monotonic()
        if not asked and now - t_first > 2.0:
            gcs.sendto(bytes(mav.param_request_list_encode(1, 0).pack(mav)), station)
            asked = True
        if now >= next_hb:
            gcs.sendto(bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)), station)
            next_hb = now + 1.0
        while now >= next_cmd:  # 50 Hz, as evenly as this loop manages
            gcs.sendto(bytes(mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
                             .pack(mav)), station)
            next_cmd = (next_cmd or now) + 0.02
    th.join()
    gcs.close()
    s = result["summary"]
    timing = json.loads((tmp_path / "rt" / "timing.json").read_text())
    up = s["modem"]["up"]["classes"]
    assert up["gcs"]["offered"] > 300 and up["gcs"]["sent"] > 5
    assert not any(k.startswith("modem_up.") for k in s["rejected"])
    # A fix waits behind at most one frame on the wire plus the station's own backlog
    # (in-process: ≤ 45.4 ms); the host's own stalls add to it here.
    assert up["position_fix"]["queue_delay_ms"]["p99"] < 100.0, up["position_fix"]
    assert got["PARAM_VALUE"] >= 23 and got["COMMAND_ACK"] > 5, got
    if _host_kept_up(s, timing, tmp_path / "rt"):
        assert not [e for e in s["events"] if e["cause"].startswith("vision")], s["events"]
        # 72-byte fixes at 18.2 Hz are 136 % of 9 600 baud: with the GCS waiting they keep
        # 1 − gcs_share of the wire (test_a_chatty_gcs_at_9600_baud_does_not_make_vision_stale).
        capacity = s["modem"]["up"]["capacity_Bps"] * (1 - s["modem"]["up"]["gcs_share"])
        assert s["counters"]["position_fixes_used"] >= \
            0.9 * min(s["vision"]["located"], capacity / 72 * s["sim_time_s"])
