"""Run inside RotorPy's own venv (see tools/rotorpy_peer.py): fly motor-speed commands open loop.

Usage: python _rotorpy_fly.py JOB.json OUT.json. Imports only RotorPy, numpy and the standard
library — never this project. Writes the state at every command step (RotorPy's frames).
"""

import json
import sys

import numpy as np
from rotorpy.vehicles.multirotor import Multirotor


def main() -> None:
    job = json.loads(open(sys.argv[1]).read())
    p = dict(job["params"])
    p["rotor_pos"] = {k: np.array(v, dtype=float) for k, v in p["rotor_pos"].items()}
    p["rotor_directions"] = np.array(p["rotor_directions"], dtype=float)
    state = {"x": np.array(job["x"], dtype=float), "v": np.zeros(3),
             "q": np.array(job["q"], dtype=float), "w": np.zeros(3), "wind": np.zeros(3),
             "rotor_speeds": np.array(job["rotor_speeds"], dtype=float)}
    vehicle = Multirotor(p, initial_state=state, control_abstraction="cmd_motor_speeds",
                         aero=False, enable_ground=False,
                         integrator_kwargs={"method": "RK45", "rtol": 1e-9, "atol": 1e-11})
    out = {"x": [], "v": [], "q": [], "w": []}

    def record(s: dict) -> None:
        for key in out:
            out[key].append([float(c) for c in s[key]])

    record(state)
    for cmd in job["cmd_motor_speeds"]:
        state = vehicle.step(state, {"cmd_motor_speeds": np.array(cmd, dtype=float)}, job["dt"])
        record(state)
    with open(sys.argv[2], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
