"""How often each telemetry stream goes down the modem: the default rates, thinned to fit.

MCU2's telemetry task runs at 10 Hz; each stream is sent every n-th tick. The nominal plan
(`NOMINAL`) is ATTITUDE 10 Hz, LOCAL_POSITION_NED 5 Hz, SERVO_OUTPUT_RAW 2 Hz, the two MCUs'
HEARTBEATs, SYS_STATUS and EXTENDED_SYS_STATE at 1 Hz. Its worst case (every field non-zero,
MAVLink 2 unsigned: 12 bytes around the payload) is

    40·10 + 40·5 + 49·2 + 2·21·1 + 55·1 + 14·1 = 809 bytes/s,

14.0 % of a 57 600-baud modem (5 760 bytes/s at 10 bits per byte) but 84 % of a 9 600-baud
one (960 bytes/s). The plan may use at most `[downlink] telemetry_share` of the capacity
(default 0.5), leaving the rest for link upkeep and for answers to the GCS: while it does
not fit, the stream that costs the most has its rate halved (its divisor doubled; the
HEARTBEATs keep 1 Hz). At 9 600 baud that gives ATTITUDE 2.5 Hz,
LOCAL_POSITION_NED 2.5 Hz, SERVO_OUTPUT_RAW 2 Hz and the 1 Hz streams: 409 bytes/s (43 %).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

TICK_HZ = 10
#: stream → (every n-th 10 Hz tick, frames per send: both MCUs send a HEARTBEAT)
NOMINAL: dict[str, tuple[int, int]] = {
    "ATTITUDE": (1, 1), "LOCAL_POSITION_NED": (2, 1), "SERVO_OUTPUT_RAW": (5, 1),
    "HEARTBEAT": (10, 2), "SYS_STATUS": (10, 1), "EXTENDED_SYS_STATE": (10, 1),
}
# Never thinned: the link monitor's input. (SYS_STATUS and EXTENDED_SYS_STATE are thinned only
# on modems far slower than 9 600 baud; they also go at once on a change, outside this plan.)
FIXED = frozenset({"HEARTBEAT"})
MAVLINK2_OVERHEAD = 12  # header 10 + CRC 2 (unsigned)


def frame_bytes(msg_type: str) -> int:
    """The largest MAVLink 2 frame of `msg_type` (payload with extensions, no trimming)."""
    cls = next(c for c in mavlink2.mavlink_map.values() if c.msgname == msg_type)
    return cls.unpacker.size + MAVLINK2_OVERHEAD


@dataclass(frozen=True)
class TelemetryPlan:
    """Each stream's tick divisor, and the budget it was fitted to."""

    every: dict[str, int]
    capacity_Bps: float | None  # None: the modem's speed is not modelled
    share: float

    def bytes_per_s(self) -> float:
        return sum(frame_bytes(n) * NOMINAL[n][1] * TICK_HZ / k for n, k in self.every.items())

    def rates_hz(self) -> dict[str, float]:
        return {n: TICK_HZ / k for n, k in self.every.items()}

    def report(self) -> dict:
        cap = self.capacity_Bps
        b = self.bytes_per_s()
        return {"capacity_Bps": cap, "telemetry_share": self.share,
                "budget_Bps": None if cap is None else cap * self.share,
                "telemetry_Bps_worst_case": b,
                "telemetry_load": None if cap is None else b / cap,
                "rates_hz": self.rates_hz()}


def telemetry_plan(baud: float, bits_per_byte: float, share: float) -> TelemetryPlan:
    """The nominal plan, thinned until its worst case fits `share` of the modem."""
    every = {n: k for n, (k, _) in NOMINAL.items()}
    cap = baud / bits_per_byte if baud > 0 else None
    plan = TelemetryPlan(dict(every), cap, share)
    if cap is None:
        return plan
    while plan.bytes_per_s() > share * cap:
        cost = {n: frame_bytes(n) * NOMINAL[n][1] / k for n, k in every.items()
                if n not in FIXED and k < 100}  # thinned to ~0.1 Hz at most
        if not cost:
            break  # only the heartbeats are left: the modem is too slow for them
        # Ties: the stream later in NOMINAL's order (less use to a pilot than ATTITUDE).
        worst = max(reversed(list(cost)), key=lambda n: cost[n])
        every[worst] *= 2
        plan = TelemetryPlan(dict(every), cap, share)
    return plan
