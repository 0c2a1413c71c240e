"""MAVLink 2 encode + decode cost per message, through the project's endpoint and mapping.

    .venv/bin/python benchmarks/bench_mavlink.py
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from benchmarks.machine import describe  # noqa: E402
from protocol import mavlink_mapping as mm  # noqa: E402
from protocol.mavlink_endpoint import MavlinkEndpoint  # noqa: E402
from protocol.records import AttitudeEstimate, PositionMeasurement  # noqa: E402
from protocol.telemetry_records import Heartbeat, MotorOutputs  # noqa: E402
from protocol.transports import InMemoryPair  # noqa: E402

CASES = {
    "VISION_POSITION_ESTIMATE": lambda: mm.vision_position_to_msg(
        PositionMeasurement(123_456, (0.01, 1.4, 0.6), 0.05)),
    "ATTITUDE": lambda: mm.attitude_to_msg(
        AttitudeEstimate(123_456, (0.01, 0.02, 0.03), (0.0, 0.1, 0.0))),
    "SERVO_OUTPUT_RAW": lambda: mm.motor_outputs_to_msg(
        MotorOutputs(123_456, (1690, 1691, 1692, 1693, 1000, 1000, 1200, 1300))),
    "HEARTBEAT": lambda: mm.heartbeat_to_msg(Heartbeat("octorotor", armed=True)),
}


def main() -> int:
    print(f"machine: {describe()}")
    mav = mavlink2.MAVLink(None, 1, 1)
    rx, _ = InMemoryPair("bench")
    ep = MavlinkEndpoint(rx, 255, 190)
    n = 5000
    for name, make in CASES.items():
        enc, dec = [], []
        for _ in range(5):
            t0 = time.perf_counter()
            frames = [bytes(make().pack(mav)) for _ in range(n)]
            t1 = time.perf_counter()
            for f in frames:
                ep.feed(f, end_of_datagram=True)
            t2 = time.perf_counter()
            enc.append((t1 - t0) / n * 1e6)
            dec.append((t2 - t1) / n * 1e6)
        e, d = statistics.median(enc), statistics.median(dec)
        print(f"{name:26} {len(frames[0]):4d} B  map+encode {e:6.1f} µs  decode {d:6.1f} µs  "
              f"total {e + d:6.1f} µs")
    assert ep.bad_frames == 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
