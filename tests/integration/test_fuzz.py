"""Hostile input on the vehicle's ingresses changes nothing and is counted (issue 7.1).

In process: 5 000 hostile datagrams (`tools.fuzz.HostileInputs`) enter MCU2's radio during
an ideal-sensor hover; the flight is bit for bit the flight without them (no input reached a
control law), every input is rejected under the cause its category predicts — a test of the
radio's parsers and checks, so on a modem fast enough for all of them to reach the parser
(`FAST_MODEM_BAUD`; the ideal sensor's fixes do not use the modem). In real time, at the
default modem settings (57 600 baud): `tools.fuzz.run_fuzz` fires 5 000 at a running
two-process session's modem and GCS ports and checks hover and counters from summary.json.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from tools.config import load_config
from tools.fuzz import FAST_MODEM_BAUD, HostileInputs, expected_causes, run_fuzz
from tools.session import InProcessSession

N = 5000


def _flight(fuzz: bool) -> tuple[InProcessSession, dict, Counter]:
    cfg = load_config(None, ['session.position_source="ideal"', "session.duration_s=6",
                             "session.settle_window_s=3", f"modem.baud={FAST_MODEM_BAUD}"])
    s = InProcessSession(cfg)
    cats: Counter[str] = Counter()
    if fuzz:
        gen = HostileInputs(seed=3)
        for k in range(N):
            data, cat = gen.next()
            cats[cat] += 1
            t = 2_000_000 + k * 700
            s.sched.at(t, s.vehicle.radio_receive, t, data)
    return s, s.run(), cats


def test_in_process_fuzz_changes_nothing_and_every_input_is_counted() -> None:
    quiet, base, _ = _flight(False)
    loud, summary, cats = _flight(True)
    for attr in ("pos", "vel", "q", "rates"):  # the same final state, bit for bit
        assert np.array_equal(np.asarray(getattr(loud.plant, attr)),
                              np.asarray(getattr(quiet.plant, attr)))
    assert loud.vehicle.mcu1.armed and loud.vehicle.services.params2["SP_X"] == 0.0
    ing = summary["ingress"]["modem_up"]
    assert ing == {"inputs": N, "accepted": 0, "rejected": N}
    assert summary["links"]["modem_up"]["delivered"] == N
    assert summary["counters"]["uplink_internal_errors"] == 0
    observed = Counter({k.split(".", 1)[1]: n for k, n in summary["rejected"].items()
                        if k.startswith("modem_up.")})
    expected, free = expected_causes(cats)
    assert all(observed[c] >= n for c, n in expected.items())  # each category's own cause
    assert sum((observed - expected).values()) == free  # the random ones: somewhere
    assert base["hover"] == summary["hover"]


def test_realtime_fuzz_at_the_modem_and_gcs_ports(tmp_path: Path) -> None:
    """16 s so that the hover figures (last 6 s) are past the initial transient."""
    fig = run_fuzz(N, 16.0, tmp_path / "fuzz", seed=5)
    assert fig["ok"], fig
    assert fig["hostile_total"] == N
    assert fig["modem_capacity_Bps"] == 5760.0  # the default 57 600 baud, 10 bits a byte
    # Nothing the vehicle would refuse crossed the modem from the GCS port: the station
    # refused it first (`ok` checks rejected{modem_up.*} == 0 exactly).
    assert fig["gcs_port"]["judged"] == N // 2 and fig["gcs_port"]["forwarded"] == 0
    assert fig["checks"]["nothing_refused_crossed_the_modem"], fig
    # The radio port's flood is more than the wire carries: its transmitter's buffer
    # dropped the excess, the rest was judged (both counted).
    rp = fig["radio_port"]
    assert rp["transmitter_overflow"] > 0 and rp["judged"] > 0
    # Exact unless the kernel dropped datagrams of a stalled process (then it is a bound).
    assert fig["valid_by_chance"] == 0 or fig["loopback_dropped"] > 0, fig
    # Hover is checked when the host kept real time (a starved 2-core host lands the
    # aircraft by the IMU failsafe with or without fuzz; `fig` says which happened).
    assert fig["checks"]["hover"] or not fig["host_kept_real_time"], fig
