"""truth.csv's writer (`firmware_sim.session_probe.TruthLog`): the bytes of each row — every
float's repr, then the pulse widths' str — whatever the values' types, written at each flush
(every 100 ms of session time by row time) and on close."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from firmware_sim.session_probe import TruthLog
from firmware_sim.vehicle_sim import TRUTH_COLUMNS


def _plant(k: int) -> SimpleNamespace:
    rng = np.random.default_rng(k)
    pos = [float(v) for v in rng.normal(size=3)]
    vel = list(rng.normal(size=3))  # numpy float64s: their repr is not a float's
    rates = [np.float64(1e-17 * k), -0.0, 1.0 / 3.0]
    euler = (np.float64(rng.normal()), 2.0**-40, -1e300)
    pwm = [1000 + k, 1500, 2000, 1100, 1200.5, 1300, 1400, 1600]
    return SimpleNamespace(pos=pos, vel=vel, rates=rates, pwm=pwm, euler=lambda: euler)


def _reference(t_us: int, p: SimpleNamespace) -> str:
    """The row as the writer formatted it before (value by value)."""
    psi, th, ph = p.euler()
    vals = [t_us / 1e6, *p.pos, *p.vel, psi, th, ph, *p.rates]
    return (",".join(repr(float(v)) for v in vals) + "," + ",".join(str(x) for x in p.pwm)
            + "\n")


def test_rows_have_the_same_bytes_and_reach_the_file_at_each_flush(tmp_path: Path) -> None:
    path = tmp_path / "truth.csv"
    log = TruthLog(path)
    header = ",".join(TRUTH_COLUMNS) + "\n"
    expected = header
    for k in range(25):  # 10 ms apart: a flush at 100 ms and 200 ms of row time
        t_us = 10_000 * k
        plant = _plant(k)
        log.row(t_us, plant)
        expected += _reference(t_us, plant)
        if k == 9:
            assert path.read_text() in ("", header)  # the first 100 ms still buffered
        if k == 10:  # row time 100 ms: everything so far handed to the OS
            assert path.read_text() == expected
    assert log.rows == 25
    log.close()
    assert path.read_text() == expected
    log.close()  # idempotent


def test_no_path_writes_nothing_but_counts_rows() -> None:
    log = TruthLog(None)
    log.row(0, _plant(0))
    log.flush()
    log.close()
    assert log.rows == 1
