"""The quadrotor plant side by side with RotorPy: same airframe, same motor commands, open loop.

RotorPy runs in its own venv, `.venv-rotorpy/` (gitignored), built on first use by
`tools.rotorpy_peer.ensure_rotorpy` (pip: `--no-deps rotorpy==3.0.0` plus numpy and scipy); the
test is skipped with the reason when that cannot be built. Set ``SITL_SKIP_ROTORPY=1`` to skip
it outright. 2 s from hover with a seeded ±0.5 % excitation of each motor (held 50 ms): the
vehicle tilts by several degrees and drifts by decimetres, and the two models must agree to
1 cm and 0.5° (they do to ~0.1 mm and ~0.003°; the remainder is the motor-lag difference,
speed vs thrust, documented in tools/rotorpy_peer.py and docs/seed002_quadrotor.md).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from firmware_sim.vehicle.quadrotor_params import hummingbird
from tools.rotorpy_peer import compare, ensure_rotorpy, excitation, fly_ours, fly_rotorpy

pytestmark = pytest.mark.peer

DT_US = 5000  # command period; our plant steps at 1 kHz within it


@pytest.fixture(scope="module")
def rotorpy_python():
    if os.environ.get("SITL_SKIP_ROTORPY", "") not in ("", "0"):
        pytest.skip("SITL_SKIP_ROTORPY is set")
    py, reason = ensure_rotorpy()
    if py is None:
        pytest.skip(reason)
    return py


def test_same_commands_same_trajectory(rotorpy_python) -> None:
    # RotorPy hard-codes g = 9.81 m/s²; the airframe is otherwise seed 002's Hummingbird.
    params = dataclasses.replace(hummingbird(), gravity_m_s2=9.81)
    commands = excitation(params, 2.0, DT_US * 1e-6, seed=7)
    start = ((0.0, 0.0, -5.0), (0.02, -0.01, 0.3))
    ours = fly_ours(params, *start, commands, DT_US)
    peer = fly_rotorpy(rotorpy_python, params, *start, commands, DT_US)
    assert ours.t_s.shape == peer.t_s.shape
    # The excitation really moves the vehicle (else agreement would prove little).
    assert np.degrees(np.abs(ours.euler[:, :2] - ours.euler[0, :2])).max() > 2.0
    assert np.abs(ours.position_ned[-1] - ours.position_ned[0]).max() > 0.05
    diff = compare(ours, peer)
    assert diff["position_m"] <= 0.01, diff
    assert diff["attitude_deg"] <= 0.5, diff
